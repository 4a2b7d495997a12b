//! `fgmpc security`: keystores for DDS Security with the verbs, arguments and file layout of
//! `ros2 security` (SROS2), so that a keystore made here serves ROS 2 nodes and the other way
//! round. The cryptography is Debian's `openssl` command: ECDSA prime256v1 keys (DDS Security
//! §9.3.1), SHA-256 signatures, governance and permissions documents signed as S/MIME
//! (`openssl smime -sign -text`, detached), which is what every DDS Security implementation reads.
//!
//! ```text
//! KEYSTORE/public/ca.cert.pem            the CA (CN=sros2CA), self-signed, 10 years
//!         /public/identity_ca.cert.pem   -> ca.cert.pem
//!         /public/permissions_ca.cert.pem -> ca.cert.pem
//!         /private/ca.key.pem            its key (identity_ca.key.pem, permissions_ca.key.pem ->)
//!         /enclaves/governance.xml, governance.p7s   the domain's rules, signed
//!         /enclaves/<enclave>/cert.pem, key.pem       the enclave's identity (CN=<enclave>)
//!                            /identity_ca.cert.pem, permissions_ca.cert.pem, governance.p7s ->
//!                            /permissions.xml, permissions.p7s   what it may publish/subscribe
//! ```

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{anyhow, bail, Context, Result};
use clap::Subcommand;

/// The CA's common name (SROS2's).
const CA_COMMON_NAME: &str = "sros2CA";
/// Validity of the CA and of identities, days.
const VALIDITY_DAYS: u32 = 3650;

/// The verbs of `ros2 security` that make keystores.
#[derive(Subcommand)]
pub enum SecurityCommand {
    /// Create a keystore: a CA, the domain's governance document signed by it.
    #[command(name = "create_keystore", alias = "create-keystore")]
    CreateKeystore {
        /// Root of the keystore (created if missing).
        #[arg(value_name = "ROOT")]
        root: PathBuf,
    },
    /// Create an enclave: an identity signed by the keystore's CA and permissions that allow
    /// every topic and service (narrow them with `create_permission`).
    #[command(name = "create_enclave", alias = "create-enclave")]
    CreateEnclave {
        /// Root of the keystore.
        #[arg(value_name = "ROOT")]
        root: PathBuf,
        /// Enclave name, a ROS namespace-like path such as `/quadrotor/mpc_node`.
        #[arg(value_name = "NAME")]
        name: String,
    },
    /// Replace an enclave's permissions with those of a policy file (SROS2's policy format).
    #[command(name = "create_permission", alias = "create-permission")]
    CreatePermission {
        /// Root of the keystore.
        #[arg(value_name = "ROOT")]
        root: PathBuf,
        /// Enclave name.
        #[arg(value_name = "NAME")]
        name: String,
        /// Policy XML file (`<policy><enclaves><enclave path=…>`).
        #[arg(value_name = "POLICY_FILE_PATH")]
        policy: PathBuf,
    },
    /// Create the keystore if needed, the enclaves named, and the enclaves and permissions of
    /// the policy files.
    #[command(name = "generate_artifacts", alias = "generate-artifacts")]
    GenerateArtifacts {
        /// Root of the keystore (default: `ROS_SECURITY_KEYSTORE`).
        #[arg(short = 'k', long = "keystore-root-path")]
        keystore: Option<PathBuf>,
        /// Enclaves to create.
        #[arg(short = 'e', long = "enclaves", num_args = 0..)]
        enclaves: Vec<String>,
        /// Policy files whose enclaves get created and their permissions written.
        #[arg(short = 'p', long = "policy-files", num_args = 0..)]
        policies: Vec<PathBuf>,
    },
    /// List the enclaves of a keystore.
    #[command(name = "list_enclaves", alias = "list-enclaves")]
    ListEnclaves {
        /// Root of the keystore.
        #[arg(value_name = "ROOT")]
        root: PathBuf,
    },
}

/// Runs one verb.
///
/// # Errors
/// A bad name or policy, a keystore that is not one, `openssl` missing or failing.
pub fn run(command: SecurityCommand) -> Result<()> {
    match command {
        SecurityCommand::CreateKeystore { root } => {
            create_keystore(&root).context("Unable to create keystore")
        }
        SecurityCommand::CreateEnclave { root, name } => {
            create_enclave(&root, &name).context("Unable to create enclave")
        }
        SecurityCommand::CreatePermission { root, name, policy } => {
            create_permission(&root, &name, &policy).context("Unable to create permission")
        }
        SecurityCommand::GenerateArtifacts {
            keystore,
            enclaves,
            policies,
        } => {
            let root = match keystore {
                Some(k) => k,
                None => std::env::var_os("ROS_SECURITY_KEYSTORE")
                    .map(PathBuf::from)
                    .ok_or_else(|| {
                        anyhow!("no -k/--keystore-root-path and ROS_SECURITY_KEYSTORE is not set")
                    })?,
            };
            generate_artifacts(&root, &enclaves, &policies).context("Unable to generate artifacts")
        }
        SecurityCommand::ListEnclaves { root } => {
            for e in list_enclaves(&root)? {
                println!("{e}");
            }
            Ok(())
        }
    }
}

/// The domain id the documents are written for: `ROS_DOMAIN_ID` or 0 (as SROS2).
fn domain_id() -> Result<u16> {
    match std::env::var("ROS_DOMAIN_ID") {
        Ok(s) if !s.trim().is_empty() => s
            .trim()
            .parse::<u16>()
            .ok()
            .filter(|d| *d <= 232)
            .ok_or_else(|| anyhow!("ROS_DOMAIN_ID={s:?}: expected an integer 0..=232")),
        _ => Ok(0),
    }
}

fn openssl(args: &[&std::ffi::OsStr], what: &str) -> Result<Vec<u8>> {
    let out = Command::new("openssl").args(args).output().map_err(|e| {
        anyhow!("{what}: cannot run openssl ({e}); install it (Debian: apt-get install openssl)")
    })?;
    if !out.status.success() {
        bail!(
            "{what}: openssl {} failed ({}): {}",
            args.iter()
                .map(|a| a.to_string_lossy())
                .collect::<Vec<_>>()
                .join(" "),
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    Ok(out.stdout)
}

/// `openssl` with string and path arguments.
macro_rules! openssl {
    ($what:expr, $($arg:expr),+ $(,)?) => {
        openssl(&[$(std::ffi::OsStr::new($arg)),+], $what)
    };
}

fn public_dir(root: &Path) -> PathBuf {
    root.join("public")
}
fn private_dir(root: &Path) -> PathBuf {
    root.join("private")
}
fn enclaves_dir(root: &Path) -> PathBuf {
    root.join("enclaves")
}

/// Whether `root` has a CA and a signed governance document (SROS2's test).
pub fn is_valid_keystore(root: &Path) -> bool {
    public_dir(root).join("permissions_ca.cert.pem").is_file()
        && public_dir(root).join("identity_ca.cert.pem").is_file()
        && private_dir(root).join("permissions_ca.key.pem").is_file()
        && private_dir(root).join("identity_ca.key.pem").is_file()
        && enclaves_dir(root).join("governance.p7s").is_file()
}

/// A symlink `dst` -> `src` (relative), replacing another file there.
fn symlink(src: &Path, dst: &Path) -> Result<()> {
    if dst.symlink_metadata().is_ok() {
        if std::fs::read_link(dst).ok().as_deref() == Some(src) {
            return Ok(());
        }
        std::fs::remove_file(dst).with_context(|| format!("removing {}", dst.display()))?;
    }
    std::os::unix::fs::symlink(src, dst)
        .with_context(|| format!("linking {} -> {}", dst.display(), src.display()))
}

/// `openssl smime -sign` of `input` by the permissions CA of `root`, as S/MIME text (detached).
fn sign(root: &Path, input: &Path, output: &Path) -> Result<()> {
    openssl!(
        &format!("signing {}", input.display()),
        "smime",
        "-sign",
        "-text",
        "-md",
        "sha256",
        "-in",
        input,
        "-out",
        output,
        "-signer",
        &public_dir(root).join("permissions_ca.cert.pem"),
        "-inkey",
        &private_dir(root).join("permissions_ca.key.pem"),
    )?;
    Ok(())
}

/// An `-subj` argument for `CN=name` (slashes escaped).
fn subject(name: &str) -> String {
    format!("/CN={}", name.replace('\\', "\\\\").replace('/', "\\/"))
}

/// The governance document of SROS2's defaults for `domain`: only authenticated participants,
/// join access control, discovery and liveliness encrypted, RTPS messages signed, and for every
/// topic read and write access control with data and metadata encrypted.
pub fn governance_xml(domain: u16) -> String {
    format!(
        r#"<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_governance.xsd">
  <domain_access_rules>
    <domain_rule>
      <domains>
        <id>{domain}</id>
      </domains>
      <allow_unauthenticated_participants>false</allow_unauthenticated_participants>
      <enable_join_access_control>true</enable_join_access_control>
      <discovery_protection_kind>ENCRYPT</discovery_protection_kind>
      <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>
      <rtps_protection_kind>SIGN</rtps_protection_kind>
      <topic_access_rules>
        <topic_rule>
          <topic_expression>*</topic_expression>
          <enable_discovery_protection>true</enable_discovery_protection>
          <enable_liveliness_protection>true</enable_liveliness_protection>
          <enable_read_access_control>true</enable_read_access_control>
          <enable_write_access_control>true</enable_write_access_control>
          <metadata_protection_kind>ENCRYPT</metadata_protection_kind>
          <data_protection_kind>ENCRYPT</data_protection_kind>
        </topic_rule>
      </topic_access_rules>
    </domain_rule>
  </domain_access_rules>
</dds>
"#
    )
}

/// `create_keystore ROOT`: directories, the CA (unless there), governance (unless there).
///
/// # Errors
/// A directory or file cannot be written, openssl fails.
pub fn create_keystore(root: &Path) -> Result<()> {
    if is_valid_keystore(root) {
        bail!("{} is already a keystore", root.display());
    }
    for d in [
        root.to_path_buf(),
        public_dir(root),
        private_dir(root),
        enclaves_dir(root),
    ] {
        std::fs::create_dir_all(&d).with_context(|| format!("creating {}", d.display()))?;
    }
    let (cert, key) = (
        public_dir(root).join("ca.cert.pem"),
        private_dir(root).join("ca.key.pem"),
    );
    let roles = [
        public_dir(root).join("identity_ca.cert.pem"),
        public_dir(root).join("permissions_ca.cert.pem"),
        private_dir(root).join("identity_ca.key.pem"),
        private_dir(root).join("permissions_ca.key.pem"),
    ];
    if !roles.iter().all(|p| p.is_file()) {
        let days = VALIDITY_DAYS.to_string();
        openssl!(
            "creating the CA",
            "req",
            "-x509",
            "-newkey",
            "ec",
            "-pkeyopt",
            "ec_paramgen_curve:prime256v1",
            "-nodes",
            "-sha256",
            "-days",
            &days,
            "-subj",
            &subject(CA_COMMON_NAME),
            "-addext",
            "basicConstraints=critical,CA:TRUE,pathlen:1",
            "-keyout",
            &key,
            "-out",
            &cert,
        )?;
        restrict(&key)?;
        for p in &roles[..2] {
            symlink(Path::new("ca.cert.pem"), p)?;
        }
        for p in &roles[2..] {
            symlink(Path::new("ca.key.pem"), p)?;
        }
    }
    let governance = enclaves_dir(root).join("governance.xml");
    if !governance.is_file() {
        std::fs::write(&governance, governance_xml(domain_id()?))
            .with_context(|| format!("writing {}", governance.display()))?;
    }
    let signed = enclaves_dir(root).join("governance.p7s");
    if !signed.is_file() {
        sign(root, &governance, &signed)?;
    }
    Ok(())
}

/// Private keys readable by their owner only.
fn restrict(key: &Path) -> Result<()> {
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(key, std::fs::Permissions::from_mode(0o600))
        .with_context(|| format!("chmod 600 {}", key.display()))
}

/// Checks an enclave name: `/` or `/`-separated tokens of letters, digits and `_`, not starting
/// with a digit, no empty token, no trailing `/` (the ROS namespace rules SROS2 applies).
///
/// # Errors
/// The name breaks one of these rules; the message says which.
pub fn check_enclave_name(name: &str) -> Result<()> {
    if name == "/" {
        return Ok(());
    }
    let Some(rest) = name.strip_prefix('/') else {
        bail!("enclave name {name:?} must start with '/'");
    };
    for token in rest.split('/') {
        if token.is_empty() {
            bail!("enclave name {name:?} has an empty token (\"//\" or a trailing '/')");
        }
        if !token.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            bail!("enclave name {name:?}: token {token:?} may hold only letters, digits and '_'");
        }
        if token.starts_with(|c: char| c.is_ascii_digit()) {
            bail!("enclave name {name:?}: token {token:?} starts with a digit");
        }
    }
    Ok(())
}

/// The directory of `enclave` in the keystore `root`.
pub fn enclave_dir(root: &Path, enclave: &str) -> PathBuf {
    let rel = enclave.trim_start_matches('/');
    if rel.is_empty() {
        enclaves_dir(root)
    } else {
        enclaves_dir(root).join(rel)
    }
}

/// A relative path from directory `from` to `to` (both under the same root, no `..` in them).
fn relative(from: &Path, to: &Path) -> PathBuf {
    let (f, t): (Vec<_>, Vec<_>) = (from.components().collect(), to.components().collect());
    let common = f.iter().zip(&t).take_while(|(a, b)| a == b).count();
    let mut out = PathBuf::new();
    for _ in common..f.len() {
        out.push("..");
    }
    for c in &t[common..] {
        out.push(c);
    }
    out
}

/// `create_enclave ROOT NAME`: the links to the CA and governance, an identity (unless there)
/// and permissions from SROS2's default policy (every topic, service and action).
///
/// # Errors
/// Not a keystore, a bad name, openssl fails.
pub fn create_enclave(root: &Path, name: &str) -> Result<()> {
    if !is_valid_keystore(root) {
        bail!(
            "{} is not a keystore (run `fgmpc security create_keystore {}`)",
            root.display(),
            root.display()
        );
    }
    check_enclave_name(name)?;
    let dir = enclave_dir(root, name);
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    for cert in ["identity_ca.cert.pem", "permissions_ca.cert.pem"] {
        symlink(
            &relative(&dir, &public_dir(root).join(cert)),
            &dir.join(cert),
        )?;
    }
    symlink(
        &relative(&dir, &enclaves_dir(root).join("governance.p7s")),
        &dir.join("governance.p7s"),
    )?;
    let (cert, key) = (dir.join("cert.pem"), dir.join("key.pem"));
    if !cert.is_file() || !key.is_file() {
        create_identity(root, name, &cert, &key)?;
    }
    let policy = Policy {
        enclaves: vec![EnclavePolicy {
            path: name.to_string(),
            profiles: vec![Profile::allow_everything()],
        }],
    };
    write_permissions(root, &policy.enclaves[0])
}

/// An ECDSA key and a certificate `CN=name` signed by the identity CA.
fn create_identity(root: &Path, name: &str, cert: &Path, key: &Path) -> Result<()> {
    let dir = cert.parent().expect("enclave directory");
    let (csr, ext) = (dir.join("cert.csr"), dir.join("cert.ext"));
    openssl!(
        &format!("creating the key of {name}"),
        "req",
        "-new",
        "-newkey",
        "ec",
        "-pkeyopt",
        "ec_paramgen_curve:prime256v1",
        "-nodes",
        "-sha256",
        "-subj",
        &subject(name),
        "-keyout",
        key,
        "-out",
        &csr,
    )?;
    restrict(key)?;
    std::fs::write(&ext, "basicConstraints=CA:FALSE\n")?;
    let days = VALIDITY_DAYS.to_string();
    let serial = format!("0x{:016x}{:08x}", random_u64()?, std::process::id());
    let signed = openssl!(
        &format!("signing the identity of {name}"),
        "x509",
        "-req",
        "-in",
        &csr,
        "-CA",
        &public_dir(root).join("identity_ca.cert.pem"),
        "-CAkey",
        &private_dir(root).join("identity_ca.key.pem"),
        "-set_serial",
        &serial,
        "-days",
        &days,
        "-sha256",
        "-extfile",
        &ext,
        "-out",
        cert,
    );
    let _ = std::fs::remove_file(&csr);
    let _ = std::fs::remove_file(&ext);
    signed.map(|_| ())
}

fn random_u64() -> Result<u64> {
    use std::io::Read;
    let mut b = [0u8; 8];
    std::fs::File::open("/dev/urandom")
        .and_then(|mut f| f.read_exact(&mut b))
        .context("reading /dev/urandom")?;
    Ok(u64::from_le_bytes(b))
}

// --- Policies (SROS2's format) and the permissions documents they make -----------------------

/// One `<topics>`, `<services>` or `<actions>` block of a profile.
#[derive(Clone, Debug, PartialEq)]
struct Rule {
    /// `topics`, `services` or `actions`.
    kind: String,
    /// Its attributes: (`publish` | `subscribe` | `request` | `reply` | `call` | `execute`,
    /// `ALLOW` | `DENY`).
    modes: Vec<(String, String)>,
    /// Names as written (absolute, relative to the profile's namespace or `~` private).
    names: Vec<String>,
}

/// A `<profile ns= node=>`.
#[derive(Clone, Debug, PartialEq)]
struct Profile {
    ns: String,
    node: String,
    rules: Vec<Rule>,
}

impl Profile {
    fn allow_everything() -> Self {
        let all = |kind: &str, a: &str, b: &str, name: &str| Rule {
            kind: kind.into(),
            modes: vec![(a.into(), "ALLOW".into()), (b.into(), "ALLOW".into())],
            names: vec![name.into()],
        };
        Self {
            ns: "/".into(),
            node: "default".into(),
            rules: vec![
                all("topics", "publish", "subscribe", "/*"),
                all("services", "reply", "request", "/*"),
                all("actions", "call", "execute", "/*"),
            ],
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
struct EnclavePolicy {
    path: String,
    profiles: Vec<Profile>,
}

#[derive(Clone, Debug, PartialEq)]
struct Policy {
    enclaves: Vec<EnclavePolicy>,
}

/// Reads a policy file.
fn load_policy(path: &Path) -> Result<Policy> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    parse_policy(&text).with_context(|| format!("policy {}", path.display()))
}

fn parse_policy(text: &str) -> Result<Policy> {
    let doc = roxmltree::Document::parse(text).context("not well-formed XML")?;
    let root = doc.root_element();
    if root.tag_name().name() != "policy" {
        bail!("root element is <{}>, not <policy>", root.tag_name().name());
    }
    fn elements<'a, 'i>(n: roxmltree::Node<'a, 'i>, tag: &str) -> Vec<roxmltree::Node<'a, 'i>> {
        n.children()
            .filter(|c| c.is_element() && c.tag_name().name() == tag)
            .collect()
    }
    let attr = |n: roxmltree::Node<'_, '_>, a: &str| -> Result<String> {
        n.attribute(a).map(str::to_string).ok_or_else(|| {
            let pos = doc.text_pos_at(n.range().start);
            anyhow!("<{}> at line {} has no {a}=", n.tag_name().name(), pos.row)
        })
    };
    let mut enclaves = vec![];
    for es in elements(root, "enclaves") {
        for e in elements(es, "enclave") {
            let path = attr(e, "path")?;
            check_enclave_name(&path)?;
            let mut profiles = vec![];
            for ps in elements(e, "profiles") {
                for p in elements(ps, "profile") {
                    let (ns, node) = (attr(p, "ns")?, attr(p, "node")?);
                    let mut rules = vec![];
                    for r in p.children().filter(|c| c.is_element()) {
                        let kind = r.tag_name().name().to_string();
                        let item = match kind.as_str() {
                            "topics" => "topic",
                            "services" => "service",
                            "actions" => "action",
                            other => bail!("profile {ns} {node}: unknown element <{other}>"),
                        };
                        let mut modes = vec![];
                        for a in r.attributes() {
                            let (m, v) = (a.name(), a.value());
                            let allowed = match item {
                                "topic" => ["publish", "subscribe"],
                                "service" => ["request", "reply"],
                                _ => ["call", "execute"],
                            };
                            if !allowed.contains(&m) {
                                bail!("<{kind}>: attribute {m} (expected {allowed:?})");
                            }
                            if v != "ALLOW" && v != "DENY" {
                                bail!("<{kind} {m}={v:?}>: expected ALLOW or DENY");
                            }
                            modes.push((m.to_string(), v.to_string()));
                        }
                        let names = elements(r, item)
                            .into_iter()
                            .map(|t| t.text().unwrap_or("").trim().to_string())
                            .collect::<Vec<_>>();
                        if let Some(empty) = names.iter().position(String::is_empty) {
                            bail!("<{kind}> of profile {ns} {node}: <{item}> {empty} is empty");
                        }
                        rules.push(Rule { kind, modes, names });
                    }
                    profiles.push(Profile { ns, node, rules });
                }
            }
            enclaves.push(EnclavePolicy { path, profiles });
        }
    }
    if enclaves.is_empty() {
        bail!("no <enclaves><enclave path=…> in the policy");
    }
    Ok(Policy { enclaves })
}

/// The fully qualified name of `name` in a profile (SROS2's rules: absolute as is, `~` under
/// the node, otherwise under the namespace).
fn qualify(name: &str, profile: &Profile) -> String {
    let ns = if profile.ns.ends_with('/') {
        profile.ns.clone()
    } else {
        format!("{}/", profile.ns)
    };
    if name.starts_with('/') {
        name.to_string()
    } else if let Some(private) = name.strip_prefix('~') {
        format!("{ns}{}{private}", profile.node)
    } else {
        format!("{ns}{name}")
    }
}

/// The DDS topics (publish, subscribe) a rule's `mode` grants, by rmw's naming.
fn dds_topics(rule: &Rule, mode: &str, profile: &Profile) -> (Vec<String>, Vec<String>) {
    let (mut publish, mut subscribe) = (vec![], vec![]);
    for n in &rule.names {
        let q = qualify(n, profile);
        let req = |s: &str| format!("rq{q}{s}Request");
        let rep = |s: &str| format!("rr{q}{s}Reply");
        let act = [
            "/_action/cancel_goal",
            "/_action/get_result",
            "/_action/send_goal",
        ];
        match mode {
            "publish" => publish.push(format!("rt{q}")),
            "subscribe" => subscribe.push(format!("rt{q}")),
            "request" => {
                publish.push(req(""));
                subscribe.push(rep(""));
            }
            "reply" => {
                publish.push(rep(""));
                subscribe.push(req(""));
            }
            "call" | "execute" => {
                let (mine, theirs) = if mode == "call" {
                    (&mut publish, &mut subscribe)
                } else {
                    (&mut subscribe, &mut publish)
                };
                mine.extend(act.iter().map(|a| req(a)));
                theirs.extend(act.iter().map(|a| rep(a)));
                theirs.push(format!("rt{q}/_action/feedback"));
                theirs.push(format!("rt{q}/_action/status"));
            }
            _ => unreachable!("checked by the parser"),
        }
    }
    (publish, subscribe)
}

fn xml_escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// One allow or deny rule: publish and subscribe topic lists, sorted, without repeats.
fn rule_xml(tag: &str, domain: u16, publish: &BTreeSet<String>, sub: &BTreeSet<String>) -> String {
    let mut out = format!(
        "      <{tag}>\n        <domains>\n          <id>{domain}</id>\n        </domains>\n"
    );
    for (what, topics) in [("publish", publish), ("subscribe", sub)] {
        if topics.is_empty() {
            continue;
        }
        out.push_str(&format!("        <{what}>\n          <topics>\n"));
        for t in topics {
            out.push_str(&format!("            <topic>{}</topic>\n", xml_escape(t)));
        }
        out.push_str(&format!("          </topics>\n        </{what}>\n"));
    }
    out.push_str(&format!("      </{tag}>\n"));
    out
}

/// The permissions document of one enclave: its grant, the deny rule (if any) before the allow
/// rule, `ros_discovery_info` allowed (our nodes publish the ROS graph there), default DENY,
/// valid while its certificate is.
fn permissions_xml(
    enclave: &EnclavePolicy,
    domain: u16,
    not_before: &str,
    not_after: &str,
) -> String {
    let mut rules = String::new();
    for qualifier in ["DENY", "ALLOW"] {
        let (mut publish, mut subscribe) = (BTreeSet::new(), BTreeSet::new());
        for p in &enclave.profiles {
            for r in &p.rules {
                for (mode, v) in &r.modes {
                    if v == qualifier {
                        let (pb, sb) = dds_topics(r, mode, p);
                        publish.extend(pb);
                        subscribe.extend(sb);
                    }
                }
            }
        }
        if !publish.is_empty() || !subscribe.is_empty() {
            let tag = if qualifier == "DENY" {
                "deny_rule"
            } else {
                "allow_rule"
            };
            rules.push_str(&rule_xml(tag, domain, &publish, &subscribe));
        }
    }
    let discovery: BTreeSet<String> = ["ros_discovery_info".to_string()].into();
    rules.push_str(&rule_xml("allow_rule", domain, &discovery, &discovery));
    let name = xml_escape(&enclave.path);
    format!(
        r#"<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_permissions.xsd">
  <permissions>
    <grant name="{name}">
      <subject_name>CN={name}</subject_name>
      <validity>
        <not_before>{not_before}</not_before>
        <not_after>{not_after}</not_after>
      </validity>
{rules}      <default>DENY</default>
    </grant>
  </permissions>
</dds>
"#
    )
}

/// The validity of a certificate as `YYYY-MM-DDTHH:MM:SS` (not before, not after).
fn cert_validity(cert: &Path) -> Result<(String, String)> {
    let out = openssl!(
        &format!("reading {}", cert.display()),
        "x509",
        "-noout",
        "-dates",
        "-dateopt",
        "iso_8601",
        "-in",
        cert,
    )?;
    let text = String::from_utf8_lossy(&out);
    let field = |key: &str| -> Result<String> {
        let v = text
            .lines()
            .find_map(|l| l.strip_prefix(key))
            .ok_or_else(|| anyhow!("{}: no {key} in {text:?}", cert.display()))?;
        // "2026-12-23 15:00:00Z" -> "2026-12-23T15:00:00"
        Ok(v.trim().trim_end_matches('Z').replacen(' ', "T", 1))
    };
    Ok((field("notBefore=")?, field("notAfter=")?))
}

/// Writes and signs the permissions of one enclave (which must have its identity).
fn write_permissions(root: &Path, enclave: &EnclavePolicy) -> Result<()> {
    let dir = enclave_dir(root, &enclave.path);
    let cert = dir.join("cert.pem");
    if !cert.is_file() {
        bail!(
            "enclave {} has no identity {} (run `fgmpc security create_enclave {} {}`)",
            enclave.path,
            cert.display(),
            root.display(),
            enclave.path
        );
    }
    let (not_before, not_after) = cert_validity(&cert)?;
    let xml = permissions_xml(enclave, domain_id()?, &not_before, &not_after);
    let path = dir.join("permissions.xml");
    std::fs::write(&path, xml).with_context(|| format!("writing {}", path.display()))?;
    sign(root, &path, &dir.join("permissions.p7s"))
}

/// `create_permission ROOT NAME POLICY`: the permissions of enclave `name` from `policy`.
///
/// # Errors
/// The policy has no such enclave or is malformed, the enclave has no identity, openssl fails.
pub fn create_permission(root: &Path, name: &str, policy: &Path) -> Result<()> {
    check_enclave_name(name)?;
    let policy = load_policy(policy)?;
    let enclave = policy
        .enclaves
        .iter()
        .find(|e| e.path == name)
        .ok_or_else(|| anyhow!("the policy has no enclave {name}"))?;
    write_permissions(root, enclave)
}

/// `generate_artifacts -k ROOT -e NAMES -p POLICIES`.
///
/// # Errors
/// As [`create_keystore`], [`create_enclave`], [`create_permission`].
pub fn generate_artifacts(root: &Path, enclaves: &[String], policies: &[PathBuf]) -> Result<()> {
    if !is_valid_keystore(root) {
        println!(
            "{} is not a valid keystore, creating new keystore",
            root.display()
        );
        create_keystore(root)?;
    }
    for e in enclaves {
        create_enclave(root, e)?;
    }
    for p in policies {
        let policy = load_policy(p)?;
        for e in &policy.enclaves {
            if !enclaves.contains(&e.path) {
                create_enclave(root, &e.path)?;
            }
            write_permissions(root, e)?;
        }
    }
    Ok(())
}

/// The enclaves of a keystore (directories with a key.pem), sorted.
///
/// # Errors
/// Not a keystore.
pub fn list_enclaves(root: &Path) -> Result<Vec<String>> {
    if !is_valid_keystore(root) {
        bail!("{} is not a keystore", root.display());
    }
    let mut found = vec![];
    let mut todo = vec![enclaves_dir(root)];
    while let Some(d) = todo.pop() {
        for entry in std::fs::read_dir(&d).with_context(|| format!("reading {}", d.display()))? {
            let p = entry?.path();
            if p.is_dir() && !p.is_symlink() {
                todo.push(p);
            } else if p.file_name().is_some_and(|n| n == "key.pem") {
                let rel = p.parent().unwrap().strip_prefix(enclaves_dir(root))?;
                found.push(format!("/{}", rel.to_string_lossy()));
            }
        }
    }
    found.sort();
    Ok(found)
}

/// Makes `root` a keystore if it is not one and creates each enclave of `enclaves` that has no
/// identity yet (with the default, allow-everything permissions); existing enclaves are kept as
/// they are. For `fgmpc run --keystore`.
///
/// # Errors
/// As [`create_keystore`] and [`create_enclave`].
pub fn ensure_enclaves(root: &Path, enclaves: &[&str]) -> Result<()> {
    if !is_valid_keystore(root) {
        create_keystore(root).context("Unable to create keystore")?;
    }
    for e in enclaves {
        let dir = enclave_dir(root, e);
        if !(dir.join("cert.pem").is_file() && dir.join("permissions.p7s").is_file()) {
            create_enclave(root, e).context("Unable to create enclave")?;
        }
    }
    Ok(())
}

/// The enclave of each process of `fgmpc run`: `/fgmpc/<binary>` for the nodes it starts,
/// [`RECORDER_ENCLAVE`] for its own participant (the recorder).
pub fn run_enclave(binary: &str) -> String {
    format!("/fgmpc/{binary}")
}

/// The enclave of `fgmpc run`'s own participant.
pub const RECORDER_ENCLAVE: &str = "/fgmpc/recorder";

/// `fgmpc run --keystore DIR`: makes `DIR` a keystore if it is not one, creates the enclaves of
/// sim_node, mpc_node and the recorder that are missing, and sets this process's
/// `ROS_SECURITY_*` to run secured and enforced (its children inherit them; [`child_env`] gives
/// each its enclave).
///
/// # Errors
/// As [`ensure_enclaves`].
pub fn secure_run(keystore: &Path) -> Result<()> {
    std::fs::create_dir_all(keystore)
        .with_context(|| format!("--keystore: creating {}", keystore.display()))?;
    let keystore = keystore
        .canonicalize()
        .with_context(|| format!("--keystore {}", keystore.display()))?;
    let enclaves = [
        run_enclave("sim_node"),
        run_enclave("mpc_node"),
        RECORDER_ENCLAVE.to_string(),
    ];
    let names: Vec<&str> = enclaves.iter().map(String::as_str).collect();
    ensure_enclaves(&keystore, &names)
        .with_context(|| format!("--keystore {}", keystore.display()))?;
    // Before any thread exists (called first thing by `fgmpc run`).
    let secured = mpc_ros::security::SecurityEnv::enforce(&keystore, RECORDER_ENCLAVE);
    for (k, v) in secured.vars() {
        std::env::set_var(k, v);
    }
    Ok(())
}

/// Whether this process runs secured (`ROS_SECURITY_ENABLE=true`, as [`secure_run`] sets).
pub fn secured() -> bool {
    std::env::var("ROS_SECURITY_ENABLE").is_ok_and(|v| v.trim() == "true")
}

/// The enclave override of a node that `fgmpc run` starts, when this process runs secured.
pub fn child_env(binary: &Path) -> Vec<(&'static str, String)> {
    match binary.file_name().and_then(|n| n.to_str()) {
        Some(name) if secured() => vec![("ROS_SECURITY_ENCLAVE_OVERRIDE", run_enclave(name))],
        _ => vec![],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn enclave_names_follow_the_namespace_rules() {
        for ok in ["/", "/a", "/quadrotor/mpc_node", "/a_1/b"] {
            check_enclave_name(ok).unwrap();
        }
        for bad in ["", "a", "/a/", "//a", "/1a", "/a-b", "/a b"] {
            assert!(check_enclave_name(bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn policy_names_become_rmw_topics() {
        let policy = parse_policy(
            r#"<policy version="0.2.0"><enclaves><enclave path="/e"><profiles>
                 <profile ns="/quadrotor" node="peer">
                   <topics subscribe="ALLOW"><topic>state</topic><topic>/clock</topic></topics>
                   <topics publish="DENY"><topic>reference</topic></topics>
                   <services request="ALLOW"><service>~/get_parameters</service></services>
                 </profile></profiles></enclave></enclaves></policy>"#,
        )
        .unwrap();
        let xml = permissions_xml(&policy.enclaves[0], 0, "A", "B");
        let deny = &xml[xml.find("<deny_rule>").unwrap()..xml.find("</deny_rule>").unwrap()];
        assert!(
            deny.contains("<topic>rt/quadrotor/reference</topic>"),
            "{xml}"
        );
        let allow = &xml[xml.find("<allow_rule>").unwrap()..];
        for t in [
            "rt/quadrotor/state",
            "rt/clock",
            "rq/quadrotor/peer/get_parametersRequest",
            "rr/quadrotor/peer/get_parametersReply",
            "ros_discovery_info",
        ] {
            assert!(allow.contains(&format!("<topic>{t}</topic>")), "{t}: {xml}");
        }
        assert!(xml.contains("<subject_name>CN=/e</subject_name>"));
    }

    #[test]
    fn bad_policies_name_what_is_wrong() {
        let err = |text: &str| format!("{:#}", parse_policy(text).unwrap_err());
        assert!(err("<policy>").contains("not well-formed"));
        assert!(err("<nope/>").contains("<policy>"));
        assert!(err("<policy><enclaves><enclave/></enclaves></policy>").contains("path="));
        assert!(err(
            r#"<policy><enclaves><enclave path="/e"><profiles><profile ns="/" node="n">
               <topics publish="MAYBE"><topic>x</topic></topics></profile></profiles>
               </enclave></enclaves></policy>"#
        )
        .contains("ALLOW or DENY"));
    }

    #[test]
    fn relative_links_climb_out_of_the_enclave() {
        assert_eq!(
            relative(Path::new("/k/enclaves/a/b"), Path::new("/k/public/ca.pem")),
            PathBuf::from("../../../public/ca.pem")
        );
    }
}
