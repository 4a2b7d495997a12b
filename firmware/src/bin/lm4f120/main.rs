//! fgmpc on the Stellaris LM4F120 LaunchPad: serves the board link on UART0 (115 200 baud),
//! timing every control step with the DWT cycle counter. Built with the `board-bench` feature it
//! prints the benchmarks as text on UART0 instead.
#![no_std]
#![no_main]

mod board;

use board::Board;
use cortex_m_rt::entry;
use fgmpc_firmware::app::{App, LinkLaw, NotConfigured};
use fgmpc_firmware::counter::Counter;
use fgmpc_firmware::laws::{Active, BoardLaws};
use mpc_core::link::{Endpoint, Fault, FaultCode, Message};

/// Heartbeat: the LED toggles every half second while the main loop runs.
const HEARTBEAT_CYCLES: u32 = board::CORE_HZ / 2;

#[entry]
fn main() -> ! {
    let Some(mut b) = board::init() else {
        // Unreachable (first and only take); the watchdog is not running yet, so just stop.
        panic!("peripherals taken twice")
    };

    if cfg!(feature = "board-bench") {
        let mut out = board::UartText(&mut b.uart);
        loop {
            // Each bench group takes well under a watchdog period (60 iterations ≈ 1 ms).
            let _ = fgmpc_firmware::bench::link_benches(&board::DwtCycles, &mut out);
            b.watchdog.feed();
            let _ = fgmpc_firmware::bench::linear_benches(&board::DwtCycles, &mut out);
            b.watchdog.feed();
            let _ = fgmpc_firmware::bench::ph_benches(&board::DwtCycles, &mut out);
            b.watchdog.feed();
            b.led.toggle();
        }
    }

    // Both controllers are linked; the linear MPC (the quadrotor by default) answers until a
    // host Hello selects the pH law (see `laws`).
    match BoardLaws::new(Active::Linear) {
        Ok(laws) => serve(b, laws),
        // Unreachable with consistent generated data; the board still answers on the link.
        Err(_) => serve(b, NotConfigured),
    }
}

/// Serves the link forever: feeds the watchdog, blinks the heartbeat, answers frames.
fn serve<L: LinkLaw>(mut b: Board, law: L) -> ! {
    let mut app = App::new(Endpoint::Lm4f120, law, board::DwtCycles);
    let uart = &mut b.uart;
    let hello = app.hello();
    app.send(&hello, &mut |bytes: &[u8]| Board::write_all(uart, bytes));
    if b.watchdog_reset {
        let fault = Message::Fault(Fault {
            code: FaultCode::WatchdogReset,
            seq: 0,
            detail: 0,
        });
        app.send(&fault, &mut |bytes: &[u8]| Board::write_all(uart, bytes));
    }
    let mut beat = b.cycles.now();
    loop {
        b.watchdog.feed();
        if b.cycles.since(beat) >= HEARTBEAT_CYCLES {
            beat = b.cycles.now();
            b.led.toggle();
        }
        if let Some(byte) = Board::try_read(uart) {
            app.on_byte(byte, &mut |bytes: &[u8]| Board::write_all(uart, bytes));
        }
    }
}

/// No debugger, no semihosting: stop here and let the watchdog reset the board.
#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    loop {
        cortex_m::asm::nop();
    }
}
