//! QEMU mps2-an386 board support: CMSDK APB UART0, SysTick, semihosting.
//!
//! Memory map (QEMU hw/arm/mps2.c, AN385/AN386): UART0 at 0x4000_4000; the core clock
//! (SYSCLK) is 25 MHz. Under `-icount shift=0` one instruction takes one virtual nanosecond, so
//! SysTick on the core clock ticks once per 40 instructions.

use core::ptr::{read_volatile, write_volatile};
use cortex_m::peripheral::{syst::SystClkSource, SYST};
use cortex_m_semihosting::{debug, nr};
use fgmpc_firmware::counter::Counter;
use mpc_core::link::CountKind;

/// Instructions per SysTick tick: 1 ns per instruction under `-icount shift=0`, 25 MHz clock.
pub const INSTRUCTIONS_PER_TICK: u32 = 40;

/// SysTick as a counter of retired instructions (valid only under `-icount shift=0`).
pub struct SysTickInstructions;

impl SysTickInstructions {
    /// Starts SysTick free-running over its full 24-bit range on the core clock.
    pub fn start(mut syst: SYST) -> Self {
        syst.set_clock_source(SystClkSource::Core);
        syst.set_reload(0x00FF_FFFF);
        syst.clear_current();
        syst.enable_counter();
        Self
    }

    /// Raw SysTick ticks since `start` (a raw reading), for calibration.
    pub fn ticks_since(start: u32) -> u32 {
        start.wrapping_sub(SYST::get_current()) & 0x00FF_FFFF
    }
}

impl Counter for SysTickInstructions {
    const KIND: CountKind = CountKind::Instructions;
    const RESOLUTION: u32 = INSTRUCTIONS_PER_TICK;

    fn now(&self) -> u32 {
        SYST::get_current()
    }

    fn since(&self, start: u32) -> u32 {
        // SysTick counts down and wraps at 2^24 ticks (0.67 s of virtual time).
        Self::ticks_since(start) * INSTRUCTIONS_PER_TICK
    }
}

/// CMSDK APB UART (ARM DDI 0479): DATA, STATE (bit 0 TX full, bit 1 RX full), CTRL (bit 0 TX
/// enable, bit 1 RX enable), INTSTATUS, BAUDDIV.
pub struct Uart {
    base: usize,
}

const DATA: usize = 0x00;
const STATE: usize = 0x04;
const CTRL: usize = 0x08;
const BAUDDIV: usize = 0x10;
const TX_FULL: u32 = 1 << 0;
const RX_FULL: u32 = 1 << 1;

impl Uart {
    /// UART0, enabled for TX and RX. QEMU ignores the baud rate but refuses to run the UART with
    /// a divider below 16; 25 MHz / 115 200 = 217.
    ///
    /// # Safety
    /// Only one `Uart` for UART0 may exist.
    pub unsafe fn uart0() -> Self {
        let uart = Self { base: 0x4000_4000 };
        uart.write(BAUDDIV, 25_000_000 / 115_200);
        uart.write(CTRL, 0b11);
        uart
    }

    fn read(&self, offset: usize) -> u32 {
        // SAFETY: an MMIO register of the UART block this value owns.
        unsafe { read_volatile((self.base + offset) as *const u32) }
    }

    fn write(&self, offset: usize, value: u32) {
        // SAFETY: as in `read`.
        unsafe { write_volatile((self.base + offset) as *mut u32, value) }
    }

    /// A received byte, if one is waiting.
    pub fn try_read(&self) -> Option<u8> {
        if self.read(STATE) & RX_FULL != 0 {
            Some(self.read(DATA) as u8)
        } else {
            None
        }
    }

    /// Sends `bytes`, waiting while the transmit buffer is full.
    pub fn write_all(&self, bytes: &[u8]) {
        for &b in bytes {
            while self.read(STATE) & TX_FULL != 0 {}
            self.write(DATA, u32::from(b));
        }
    }
}

/// Semihosting console output, for test logs only.
pub struct Console;

impl core::fmt::Write for Console {
    fn write_str(&mut self, s: &str) -> core::fmt::Result {
        cortex_m_semihosting::hio::hstdout()
            .and_then(|mut h| h.write_all(s.as_bytes()))
            .map_err(|_| core::fmt::Error)
    }
}

/// The semihosting command line (`-semihosting-config ...,arg=MODE`, or `-append`), copied into
/// `buf`; empty if there is none.
pub fn cmdline(buf: &mut [u8; 128]) -> &str {
    let mut block = [buf.as_mut_ptr() as usize, buf.len()];
    // SAFETY: SYS_GET_CMDLINE writes at most block[1] bytes into buf and the length into
    // block[1]; both outlive the call.
    let rc =
        unsafe { cortex_m_semihosting::syscall1(nr::GET_CMDLINE, block.as_mut_ptr() as usize) };
    let len = if rc == 0 { block[1].min(buf.len()) } else { 0 };
    core::str::from_utf8(&buf[..len]).unwrap_or("")
}

/// Ends the QEMU run with exit status 0 (`true`) or 1.
pub fn exit(success: bool) -> ! {
    debug::exit(if success {
        debug::EXIT_SUCCESS
    } else {
        debug::EXIT_FAILURE
    });
    #[allow(clippy::empty_loop)] // Unreachable: QEMU has exited; the loop satisfies `!`.
    loop {}
}

extern "C" {
    /// End of .bss/.uninit: the lowest address the stack may grow to (cortex-m-rt).
    static _stack_end: u32;
    /// Initial stack pointer, the top of RAM (cortex-m-rt).
    static _stack_start: u32;
}

const PAINT: u32 = 0xA5A5_5A5A;

/// Fills the unused stack (from the end of .bss up to just below the current stack pointer)
/// with a pattern, so [`stack_high_water`] can tell how deep the stack went.
pub fn paint_stack() {
    let bottom = core::ptr::addr_of!(_stack_end) as usize;
    let sp = cortex_m::register::msp::read() as usize;
    let mut a = bottom;
    // Leave 64 bytes below the stack pointer for this function's own frame.
    while a + 4 <= sp.saturating_sub(64) {
        // SAFETY: [bottom, sp - 64) is RAM that no live object occupies.
        unsafe { write_volatile(a as *mut u32, PAINT) };
        a += 4;
    }
}

/// Bytes of stack used since [`paint_stack`]: from the top of RAM down to the deepest word
/// that lost its pattern.
pub fn stack_high_water() -> usize {
    let bottom = core::ptr::addr_of!(_stack_end) as usize;
    let top = core::ptr::addr_of!(_stack_start) as usize;
    let mut a = bottom;
    // SAFETY: reads of RAM between the end of .bss and the top of the stack.
    while a < top && unsafe { read_volatile(a as *const u32) } == PAINT {
        a += 4;
    }
    top - a
}
