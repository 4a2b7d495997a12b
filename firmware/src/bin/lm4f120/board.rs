//! LM4F120 LaunchPad board support: 80 MHz clock, UART0, DWT cycle counter, LED, watchdog.
//!
//! No semihosting here: without a debugger attached it hard-faults.

use cortex_m::peripheral::{DCB, DWT};
use embedded_hal::digital::v2::OutputPin;
use embedded_hal::serial::{Read, Write};
use fgmpc_firmware::counter::Counter;
use mpc_core::link::CountKind;
use tm4c123x_hal::gpio::gpioa::{PA0, PA1};
use tm4c123x_hal::gpio::gpiof::PF3;
use tm4c123x_hal::gpio::{AlternateFunction, Output, PushPull, AF1};
use tm4c123x_hal::prelude::*;
use tm4c123x_hal::serial::{NewlineMode, Serial, UART0};
use tm4c123x_hal::sysctl::{self, CrystalFrequency, Oscillator, PllOutputFrequency, SystemClock};
use tm4c123x_hal::tm4c123x::WATCHDOG0;

/// Core clock: the 16 MHz crystal through the PLL.
pub const CORE_HZ: u32 = 80_000_000;

/// UART0 on PA0 (RX) / PA1 (TX), wired to the LaunchPad's debug USB (ICDI virtual COM port).
pub type Uart0 = Serial<
    UART0,
    PA1<AlternateFunction<AF1, PushPull>>,
    PA0<AlternateFunction<AF1, PushPull>>,
    (),
    (),
>;

/// DWT CYCCNT: core clock cycles.
pub struct DwtCycles;

impl Counter for DwtCycles {
    const KIND: CountKind = CountKind::Cycles;
    const RESOLUTION: u32 = 1;

    fn now(&self) -> u32 {
        DWT::cycle_count()
    }

    fn since(&self, start: u32) -> u32 {
        // 32 bits wrap after 53 s at 80 MHz, far longer than anything timed here.
        DWT::cycle_count().wrapping_sub(start)
    }
}

/// Watchdog 0: interrupt on the first time-out, reset on the second.
pub struct Watchdog {
    wdt: WATCHDOG0,
}

impl Watchdog {
    /// Reloads the time-out.
    pub fn feed(&mut self) {
        // Writing any value to WDTICR clears the interrupt and reloads the counter.
        self.wdt.icr.write(|w| unsafe { w.bits(1) });
    }
}

/// Heartbeat LED (green, PF3).
pub struct Led {
    pin: PF3<Output<PushPull>>,
    on: bool,
}

impl Led {
    /// Inverts the LED.
    pub fn toggle(&mut self) {
        self.on = !self.on;
        // GPIO writes on this chip cannot fail (the error type is Infallible).
        let _ = if self.on {
            OutputPin::set_high(&mut self.pin)
        } else {
            OutputPin::set_low(&mut self.pin)
        };
    }
}

/// Everything the application needs from the board.
pub struct Board {
    /// Link UART, 115 200 baud 8N1.
    pub uart: Uart0,
    /// Cycle counter.
    pub cycles: DwtCycles,
    /// Watchdog, already running.
    pub watchdog: Watchdog,
    /// Heartbeat LED.
    pub led: Led,
    /// The last reset came from the watchdog.
    pub watchdog_reset: bool,
}

/// Watchdog time-out in core cycles (0.5 s; the reset comes after a second time-out).
const WATCHDOG_TIMEOUT: u32 = CORE_HZ / 2;

/// Brings the board up. `None` if the peripherals were already taken.
pub fn init() -> Option<Board> {
    let p = tm4c123x_hal::Peripherals::take()?;
    let mut cp = tm4c123x_hal::CorePeripherals::take()?;

    let watchdog_reset = p.SYSCTL.resc.read().wdt0().bit_is_set();
    // Clear the reset causes so the next boot reports its own.
    p.SYSCTL.resc.write(|w| unsafe { w.bits(0) });

    let mut sc = p.SYSCTL.constrain();
    sc.clock_setup.oscillator = Oscillator::Main(
        CrystalFrequency::_16mhz,
        SystemClock::UsePll(PllOutputFrequency::_80_00mhz),
    );
    let clocks = sc.clock_setup.freeze();

    enable_cycle_counter(&mut cp.DCB, &mut cp.DWT);

    let mut porta = p.GPIO_PORTA.split(&sc.power_control);
    let uart = Serial::uart0(
        p.UART0,
        porta.pa1.into_af_push_pull::<AF1>(&mut porta.control),
        porta.pa0.into_af_push_pull::<AF1>(&mut porta.control),
        (),
        (),
        115_200_u32.bps(),
        NewlineMode::Binary,
        &clocks,
        &sc.power_control,
    );

    let portf = p.GPIO_PORTF.split(&sc.power_control);
    let led = Led {
        pin: portf.pf3.into_push_pull_output(),
        on: false,
    };

    sysctl::control_power(
        &sc.power_control,
        sysctl::Domain::Watchdog0,
        sysctl::RunMode::Run,
        sysctl::PowerState::On,
    );
    let wdt = p.WATCHDOG0;
    wdt.lock.write(|w| unsafe { w.bits(0x1ACC_E551) });
    wdt.load.write(|w| unsafe { w.bits(WATCHDOG_TIMEOUT) });
    wdt.ctl.write(|w| w.inten().set_bit().resen().set_bit());
    wdt.lock.write(|w| unsafe { w.bits(0) });

    Some(Board {
        uart,
        cycles: DwtCycles,
        watchdog: Watchdog { wdt },
        led,
        watchdog_reset,
    })
}

fn enable_cycle_counter(dcb: &mut DCB, dwt: &mut DWT) {
    dcb.enable_trace();
    DWT::unlock();
    dwt.set_cycle_count(0);
    dwt.enable_cycle_counter();
}

impl Board {
    /// A received byte, if one is waiting (receive errors drop the byte; the CRC catches the
    /// damaged frame).
    pub fn try_read(uart: &mut Uart0) -> Option<u8> {
        uart.read().ok()
    }

    /// Sends `bytes`, waiting while the FIFO is full.
    pub fn write_all(uart: &mut Uart0, bytes: &[u8]) {
        for &b in bytes {
            // The error type is Infallible: only WouldBlock repeats.
            while uart.write(b).is_err() {}
        }
    }
}

/// UART text output for the bench build.
pub struct UartText<'a>(pub &'a mut Uart0);

impl core::fmt::Write for UartText<'_> {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        Board::write_all(self.0, s.as_bytes());
        Ok(())
    }
}
