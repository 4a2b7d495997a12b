// A Fast DDS client of a node's rcl_interfaces parameter services, laid out as rmw_fastrtps
// lays them out (tests/tests/interop_params.rs builds it with the types fastddsgen generates from
// rcl_interfaces.idl). Run it only inside a loopback-only network namespace: its participant
// uses UDPv4 on 127.0.0.1 only (no shared memory, no multicast) and finds the nodes by unicast at
// the well-known discovery ports of domain 0's participants 0-4.
//
//   fastdds_params_client TIMEOUT NODE
//
// As rmw_fastrtps: the request is the bare rcl_interfaces request on rq/NODE/<service>Request;
// its related-sample-identity carries the GUID of our reply reader; a reply on
// rr/NODE/<service>Reply is ours when its related-sample-identity names that reader (or our
// request writer) and the request's sequence number. Calls, in order, each answer printed as a
// JSON line {"call": …}:
//   list (all), describe [controller.solver.iterations, plant], get [controller.solver.iterations],
//   set controller.solver.iterations = 20, get it, set controller.output_weights with a negative
//   weight, set_parameters_atomically [controller.solver.iterations = 25, plant = "ph"], get it.
// Then {"replies": {…}, "named_reader", "named_writer"}: how many replies came for each request,
// and how many named our reader or our writer. Exit 0 when every call was
// answered, 1 on a timeout (a line on stderr says which).
#include <fastdds/dds/domain/DomainParticipant.hpp>
#include <fastdds/dds/domain/DomainParticipantFactory.hpp>
#include <fastdds/dds/publisher/DataWriter.hpp>
#include <fastdds/dds/publisher/Publisher.hpp>
#include <fastdds/dds/subscriber/DataReader.hpp>
#include <fastdds/dds/subscriber/SampleInfo.hpp>
#include <fastdds/dds/subscriber/Subscriber.hpp>
#include <fastdds/dds/topic/TypeSupport.hpp>
#include <fastdds/rtps/common/WriteParams.h>
#include <fastdds/rtps/transport/UDPv4TransportDescriptor.h>
#include <fastrtps/utils/IPLocator.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "rcl_interfacesPubSubTypes.h"

using namespace eprosima::fastdds::dds;
using eprosima::fastrtps::rtps::GUID_t;
using eprosima::fastrtps::rtps::IPLocator;
using eprosima::fastrtps::rtps::Locator_t;
using eprosima::fastrtps::rtps::SequenceNumber_t;
using eprosima::fastrtps::rtps::WriteParams;
namespace msg = rcl_interfaces::msg;
namespace srv = rcl_interfaces::srv;

namespace {

using Clock = std::chrono::steady_clock;
Clock::time_point deadline;

void emit(const std::string& line) {
    std::fwrite(line.data(), 1, line.size(), stdout);
    std::fputc('\n', stdout);
    std::fflush(stdout);
}

std::string quoted(const std::string& s) {
    std::string o = "\"";
    for (char c : s) {
        if (c == '"' || c == '\\') {
            o += '\\';
            o += c;
        } else if (static_cast<unsigned char>(c) < 0x20) {
            char buf[8];
            std::snprintf(buf, sizeof buf, "\\u%04x", c);
            o += buf;
        } else {
            o += c;
        }
    }
    return o + "\"";
}

std::string number(double v) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.17g", v);
    return buf;
}

std::string json(const msg::ParameterValue& v) {
    std::ostringstream o;
    o << "{\"type\": " << int(v.type()) << ", \"integer_value\": " << v.integer_value()
      << ", \"double_value\": " << number(v.double_value())
      << ", \"string_value\": " << quoted(v.string_value()) << ", \"double_array_value\": [";
    for (size_t i = 0; i < v.double_array_value().size(); ++i) {
        o << (i ? ", " : "") << number(v.double_array_value()[i]);
    }
    o << "]}";
    return o.str();
}

std::string json(const msg::SetParametersResult& r) {
    return std::string("{\"successful\": ") + (r.successful() ? "true" : "false") +
           ", \"reason\": " + quoted(r.reason()) + "}";
}

msg::ParameterValue integer(long long i) {
    msg::ParameterValue v;
    v.type(2);
    v.integer_value(i);
    return v;
}

msg::ParameterValue doubles(const std::vector<double>& d) {
    msg::ParameterValue v;
    v.type(8);
    v.double_array_value(d);
    return v;
}

msg::ParameterValue text(const std::string& s) {
    msg::ParameterValue v;
    v.type(4);
    v.string_value(s);
    return v;
}

msg::Parameter parameter(const std::string& name, const msg::ParameterValue& v) {
    msg::Parameter p;
    p.name(name);
    p.value(v);
    return p;
}

struct Timeout {
    std::string what;
};

// How many replies each request got, in call order.
std::vector<std::pair<std::string, int>> replies;
// Replies whose related-sample-identity names our reply reader (as rmw_fastrtps's server
// answers), and those naming our request writer.
int named_reader = 0;
int named_writer = 0;

template <class Req, class ReqType, class Resp, class RespType>
class Service {
  public:
    Service(DomainParticipant* p, Publisher* pub, Subscriber* sub, const std::string& node,
            const std::string& name)
        : name_(name), req_type_(new ReqType()), resp_type_(new RespType()) {
        req_type_.register_type(p);
        resp_type_.register_type(p);
        // rmw_qos_profile_services_default: reliable, volatile, keep last 10.
        Topic* rq = p->create_topic("rq" + node + "/" + name + "Request", req_type_.get_type_name(),
                                    TOPIC_QOS_DEFAULT);
        Topic* rr = p->create_topic("rr" + node + "/" + name + "Reply", resp_type_.get_type_name(),
                                    TOPIC_QOS_DEFAULT);
        DataWriterQos wq = DATAWRITER_QOS_DEFAULT;
        wq.reliability().kind = RELIABLE_RELIABILITY_QOS;
        wq.durability().kind = VOLATILE_DURABILITY_QOS;
        wq.history().kind = KEEP_LAST_HISTORY_QOS;
        wq.history().depth = 10;
        DataReaderQos rq_qos = DATAREADER_QOS_DEFAULT;
        rq_qos.reliability().kind = RELIABLE_RELIABILITY_QOS;
        rq_qos.durability().kind = VOLATILE_DURABILITY_QOS;
        rq_qos.history().kind = KEEP_LAST_HISTORY_QOS;
        rq_qos.history().depth = 10;
        writer_ = pub->create_datawriter(rq, wq);
        reader_ = sub->create_datareader(rr, rq_qos);
        if (writer_ == nullptr || reader_ == nullptr) {
            std::fprintf(stderr, "cannot create the endpoints of %s\n", name.c_str());
            std::exit(2);
        }
    }

    bool matched() {
        PublicationMatchedStatus w;
        SubscriptionMatchedStatus r;
        writer_->get_publication_matched_status(w);
        reader_->get_subscription_matched_status(r);
        return w.current_count > 0 && r.current_count > 0;
    }

    Resp call(Req& req) {
        WriteParams params;
        params.related_sample_identity().writer_guid(reader_->guid());
        if (!writer_->write(&req, params)) {
            throw Timeout{"write of the " + name_ + " request failed"};
        }
        SequenceNumber_t seq = params.sample_identity().sequence_number();
        sent_.push_back(seq);
        replies.emplace_back(name_ + "/" + std::to_string(seq.to64long()), 0);
        Resp found;
        bool got = false;
        while (Clock::now() < deadline) {
            drain([&](const Resp& r, SequenceNumber_t s) {
                if (s == seq) {
                    found = r;
                    got = true;
                }
            });
            if (got) {
                return found;
            }
            std::this_thread::sleep_for(std::chrono::milliseconds(2));
        }
        throw Timeout{"no reply to " + name_};
    }

    // Takes every waiting reply; counts ours and hands them to `on`.
    template <class F>
    void drain(F on) {
        Resp r;
        SampleInfo info;
        while (reader_->take_next_sample(&r, &info) == ReturnCode_t::RETCODE_OK) {
            if (!info.valid_data) {
                continue;
            }
            const GUID_t& to = info.related_sample_identity.writer_guid();
            if (to != reader_->guid() && to != writer_->guid()) {
                continue;
            }
            ++(to == reader_->guid() ? named_reader : named_writer);
            SequenceNumber_t s = info.related_sample_identity.sequence_number();
            std::string key = name_ + "/" + std::to_string(s.to64long());
            for (auto& [k, n] : replies) {
                if (k == key) {
                    ++n;
                }
            }
            on(r, s);
        }
    }

    void drain() {
        drain([](const Resp&, SequenceNumber_t) {});
    }

  private:
    std::string name_;
    TypeSupport req_type_;
    TypeSupport resp_type_;
    DataWriter* writer_ = nullptr;
    DataReader* reader_ = nullptr;
    std::vector<SequenceNumber_t> sent_;
};

using List = Service<srv::ListParameters_Request, srv::ListParameters_RequestPubSubType,
                     srv::ListParameters_Response, srv::ListParameters_ResponsePubSubType>;
using Describe =
    Service<srv::DescribeParameters_Request, srv::DescribeParameters_RequestPubSubType,
            srv::DescribeParameters_Response, srv::DescribeParameters_ResponsePubSubType>;
using Get = Service<srv::GetParameters_Request, srv::GetParameters_RequestPubSubType,
                    srv::GetParameters_Response, srv::GetParameters_ResponsePubSubType>;
using Set = Service<srv::SetParameters_Request, srv::SetParameters_RequestPubSubType,
                    srv::SetParameters_Response, srv::SetParameters_ResponsePubSubType>;
using SetAtomically =
    Service<srv::SetParametersAtomically_Request, srv::SetParametersAtomically_RequestPubSubType,
            srv::SetParametersAtomically_Response,
            srv::SetParametersAtomically_ResponsePubSubType>;

DomainParticipant* loopback_participant() {
    DomainParticipantQos q = PARTICIPANT_QOS_DEFAULT;
    q.name("fgmpc_fastdds_params_client");
    q.wire_protocol().participant_id = 11;
    q.transport().use_builtin_transports = false;
    auto udp = std::make_shared<eprosima::fastdds::rtps::UDPv4TransportDescriptor>();
    udp->interfaceWhiteList.push_back("127.0.0.1");
    q.transport().user_transports.push_back(udp);
    Locator_t local;
    IPLocator::setIPv4(local, "127.0.0.1");
    q.wire_protocol().default_unicast_locator_list.push_back(local);
    q.wire_protocol().builtin.metatrafficUnicastLocatorList.push_back(local);
    // Domain 0's participants 0-4: discovery port 7400 + 10 + 2 * id.
    for (int id = 0; id < 5; ++id) {
        Locator_t peer;
        IPLocator::setIPv4(peer, "127.0.0.1");
        peer.port = 7410 + 2 * id;
        q.wire_protocol().builtin.initialPeersList.push_back(peer);
    }
    return DomainParticipantFactory::get_instance()->create_participant(0, q);
}

}  // namespace

int main(int argc, char** argv) {
    if (argc != 3) {
        std::fprintf(stderr, "usage: fastdds_params_client TIMEOUT NODE\n");
        return 2;
    }
    deadline = Clock::now() + std::chrono::milliseconds(long(std::atof(argv[1]) * 1000));
    const std::string node = argv[2];
    DomainParticipant* p = loopback_participant();
    if (p == nullptr) {
        std::fprintf(stderr, "cannot create the participant\n");
        return 2;
    }
    Publisher* pub = p->create_publisher(PUBLISHER_QOS_DEFAULT);
    Subscriber* sub = p->create_subscriber(SUBSCRIBER_QOS_DEFAULT);
    List list(p, pub, sub, node, "list_parameters");
    Describe describe(p, pub, sub, node, "describe_parameters");
    Get get(p, pub, sub, node, "get_parameters");
    Set set(p, pub, sub, node, "set_parameters");
    SetAtomically set_atomically(p, pub, sub, node, "set_parameters_atomically");
    try {
        while (!(list.matched() && describe.matched() && get.matched() && set.matched() &&
                 set_atomically.matched())) {
            if (Clock::now() > deadline) {
                throw Timeout{"the parameter services of " + node + " did not match"};
            }
            std::this_thread::sleep_for(std::chrono::milliseconds(20));
        }
        emit("\"ready\"");

        srv::ListParameters_Request lr;
        lr.depth(0);
        auto listed = list.call(lr);
        std::ostringstream o;
        o << "{\"call\": \"list\", \"names\": [";
        for (size_t i = 0; i < listed.result().names().size(); ++i) {
            o << (i ? ", " : "") << quoted(listed.result().names()[i]);
        }
        o << "]}";
        emit(o.str());

        srv::DescribeParameters_Request dr;
        dr.names({"controller.solver.iterations", "plant"});
        auto described = describe.call(dr);
        o.str("");
        o << "{\"call\": \"describe\", \"descriptors\": [";
        for (size_t i = 0; i < described.descriptors().size(); ++i) {
            const auto& d = described.descriptors()[i];
            o << (i ? ", " : "") << "{\"name\": " << quoted(d.name()) << ", \"type\": " << int(d.type())
              << ", \"read_only\": " << (d.read_only() ? "true" : "false")
              << ", \"description\": " << quoted(d.description()) << ", \"integer_range_from\": "
              << (d.integer_range().empty() ? std::string("null")
                                            : std::to_string(d.integer_range()[0].from_value()))
              << "}";
        }
        o << "]}";
        emit(o.str());

        auto get_iterations = [&](const char* label) {
            srv::GetParameters_Request gr;
            gr.names({"controller.solver.iterations"});
            auto got = get.call(gr);
            emit(std::string("{\"call\": \"get\", \"label\": \"") + label + "\", \"values\": [" +
                 (got.values().empty() ? std::string() : json(got.values()[0])) + "]}");
        };
        get_iterations("before");

        auto set_one = [&](const char* label, const msg::Parameter& param) {
            srv::SetParameters_Request sr;
            sr.parameters({param});
            auto r = set.call(sr);
            emit(std::string("{\"call\": \"set\", \"label\": \"") + label + "\", \"results\": [" +
                 (r.results().empty() ? std::string() : json(r.results()[0])) + "]}");
        };
        set_one("iterations", parameter("controller.solver.iterations", integer(20)));
        get_iterations("after_set");
        set_one("negative_weight",
                parameter("controller.output_weights", doubles({10, 10, -1, 1, 1, 3})));

        srv::SetParametersAtomically_Request ar;
        ar.parameters({parameter("controller.solver.iterations", integer(25)),
                       parameter("plant", text("ph"))});
        auto atomic = set_atomically.call(ar);
        emit("{\"call\": \"set_atomically\", \"result\": " + json(atomic.result()) + "}");
        get_iterations("after_refusals");

        // Late duplicates would have arrived by now.
        std::this_thread::sleep_for(std::chrono::milliseconds(300));
        list.drain();
        describe.drain();
        get.drain();
        set.drain();
        set_atomically.drain();
        o.str("");
        o << "{\"replies\": {";
        for (size_t i = 0; i < replies.size(); ++i) {
            o << (i ? ", " : "") << quoted(replies[i].first) << ": " << replies[i].second;
        }
        o << "}, \"named_reader\": " << named_reader << ", \"named_writer\": " << named_writer
          << "}";
        emit(o.str());
    } catch (const Timeout& t) {
        std::fprintf(stderr, "timeout: %s\n", t.what.c_str());
        return 1;
    }
    p->delete_contained_entities();
    DomainParticipantFactory::get_instance()->delete_participant(p);
    return 0;
}
