//! The third Cortex-M4F image: the controller in the loop of a body simulated on the host
//! (processor in the loop). It waits on UART0 for frames of the link
//! ([`rollover_firmware_api::wire`]), and answers each: a hello builds the static controller
//! from the host's configuration, a sensor frame runs one tick and sends back the commands,
//! theta and mode, a request or a query goes to the controller, a bye ends the run (exit 0).
//!
//! A frame that arrives again with the seq of the last one (the host's retry after a lost or
//! damaged reply) is answered from the copy of that reply: a tick never runs twice for one
//! frame. A chunk that does not decode is answered with a nack, so that the host sends again
//! at once. Each tick is bracketed by `marker_tick_start` and the end marker of the mode the
//! frame arrived in, as in the scenario image, for instruction counts under QEMU's plugin.
//!
//! The UART is the CMSDK APB UART0 of the MPS2-AN386 (0x4000_4000, 25 MHz APB clock): 8N1,
//! polled, with the receive interrupt enabled in the NVIC but masked (PRIMASK), so that `wfi`
//! sleeps until a byte arrives (QEMU idles instead of spinning). Run:
//! `qemu-system-arm -machine mps2-an386 -cpu cortex-m4 -nographic -monitor none
//!  -semihosting-config enable=on,target=native -chardev socket,id=link,path=SOCKET
//!  -serial chardev:link -kernel target/thumbv7em-none-eabihf/release/rollover-m4f-pil`
//! with the host listening on SOCKET (`rollover_host_sim::pil` does all of this).
#![cfg_attr(target_os = "none", no_std)]
#![cfg_attr(target_os = "none", no_main)]

#[cfg(target_os = "none")]
#[path = "../semihosting.rs"]
mod semihosting;

#[cfg(target_os = "none")]
mod pil_image {
    use cortex_m_semihosting::{debug, hprintln};
    use rollover_core::trace::BufferTooSmall;
    use rollover_firmware_api::wire::{
        self, Decoder, Frame, HelloAck, HostMessage, Learned, LinkStats, MAX_FRAME_BYTES, Nack,
        RequestAck, TargetMessage, TickReply,
    };
    use rollover_firmware_api::{CommandFrame, MUSCLES, Mode, Status, ffi, scenario};

    /// The CMSDK APB UART (ARM DDI0479C, section 4.3), polled.
    struct Uart {
        base: usize,
    }

    /// UART0 of the MPS2-AN386.
    const UART0: usize = 0x4000_4000;
    /// Its receive interrupt (IRQ 0; transmit is IRQ 1).
    const UART0_RX_IRQ: u32 = 0;
    const DATA: usize = 0x00;
    const STATE: usize = 0x04;
    const CTRL: usize = 0x08;
    const INTSTATUS: usize = 0x0C;
    const BAUDDIV: usize = 0x10;
    const STATE_TX_FULL: u32 = 1 << 0;
    const STATE_RX_FULL: u32 = 1 << 1;
    const CTRL_TX_EN: u32 = 1 << 0;
    const CTRL_RX_EN: u32 = 1 << 1;
    const CTRL_RX_INTEN: u32 = 1 << 3;
    const INT_RX: u32 = 1 << 1;
    /// APB clock of the MPS2 FPGA images, Hz.
    const PCLK_HZ: u32 = 25_000_000;
    /// The line rate a real MPS2 would run at (QEMU's socket ignores it).
    const BAUD: u32 = 115_200;
    /// NVIC set-enable and clear-pending registers for IRQs 0-31.
    const NVIC_ISER0: usize = 0xE000_E100;
    const NVIC_ICPR0: usize = 0xE000_E280;

    impl Uart {
        /// Enables UART0 for polled transmit and receive; a received byte wakes `wfi`.
        fn init() -> Self {
            let uart = Uart { base: UART0 };
            uart.write_reg(BAUDDIV, PCLK_HZ / BAUD);
            uart.write_reg(CTRL, CTRL_TX_EN | CTRL_RX_EN | CTRL_RX_INTEN);
            // The receive interrupt wakes `wfi` but is never taken: PRIMASK masks it.
            cortex_m::interrupt::disable();
            // SAFETY: NVIC_ISER0 is the Cortex-M NVIC's set-enable register for IRQs 0-31;
            // writing a 1 enables only that IRQ, which is masked by PRIMASK (no handler runs).
            unsafe { core::ptr::write_volatile(NVIC_ISER0 as *mut u32, 1 << UART0_RX_IRQ) };
            uart
        }

        fn read_reg(&self, offset: usize) -> u32 {
            // SAFETY: `base + offset` is one of the UART's 32-bit registers (an MMIO address
            // of the MPS2-AN386 memory map, aligned, always mapped).
            unsafe { core::ptr::read_volatile((self.base + offset) as *const u32) }
        }

        fn write_reg(&self, offset: usize, value: u32) {
            // SAFETY: as `read_reg`; the UART's registers take 32-bit writes.
            unsafe { core::ptr::write_volatile((self.base + offset) as *mut u32, value) }
        }

        /// The next received byte; sleeps until one arrives.
        fn read_byte(&self) -> u8 {
            loop {
                if self.read_reg(STATE) & STATE_RX_FULL != 0 {
                    let byte = self.read_reg(DATA) as u8;
                    // Lower the interrupt and its NVIC pending bit; a byte that arrived in
                    // between is still seen by STATE on the next call, before any `wfi`.
                    self.write_reg(INTSTATUS, INT_RX);
                    // SAFETY: NVIC_ICPR0 is the NVIC's clear-pending register for IRQs 0-31;
                    // writing a 1 clears only UART0's receive IRQ.
                    unsafe { core::ptr::write_volatile(NVIC_ICPR0 as *mut u32, 1 << UART0_RX_IRQ) };
                    return byte;
                }
                cortex_m::asm::wfi();
            }
        }

        /// Sends `bytes`, waiting while the transmit buffer is full.
        fn write(&self, bytes: &[u8]) {
            for &b in bytes {
                while self.read_reg(STATE) & STATE_TX_FULL != 0 {}
                self.write_reg(DATA, u32::from(b));
            }
        }
    }

    /// The end marker of the mode a tick's frame arrived in (`scripts/m4f-insns.sh`).
    fn mark_end(mode: Mode) {
        match mode {
            Mode::Explore => scenario::marker_end_explore(),
            Mode::Consolidate => scenario::marker_end_consolidate(),
            Mode::Rest => scenario::marker_end_rest(),
            Mode::Execute => scenario::marker_end_execute(),
        }
    }

    /// The target's end of the link: the decoder and the copy of the last reply.
    struct Link {
        decoder: Decoder<HostMessage>,
        /// Seq of the last message answered.
        last_seq: Option<u32>,
        reply: [u8; MAX_FRAME_BYTES],
        reply_len: usize,
        resent: u32,
    }

    impl Link {
        fn stats(&self) -> LinkStats {
            self.decoder.counters().stats(self.resent)
        }

        /// Encodes `message` answering `seq` into the reply copy; its bytes.
        fn keep(&mut self, seq: u32, message: &TargetMessage) -> Result<&[u8], BufferTooSmall> {
            self.reply_len = wire::encode(seq, message, &mut self.reply)?;
            Ok(self.reply.get(..self.reply_len).unwrap_or(&[]))
        }
    }

    /// The answer to `message`, and whether the run is over.
    fn answer(message: HostMessage, link: LinkStats) -> (TargetMessage, bool) {
        let not_ready =
            |status| TargetMessage::HelloAck(HelloAck { status, muscles: MUSCLES as u16, link });
        match message {
            HostMessage::Hello(header) => {
                let status = if usize::from(header.muscles) == MUSCLES {
                    ffi::init_static(header.config)
                } else {
                    Status::ErrConfig
                };
                (TargetMessage::HelloAck(HelloAck { status, muscles: MUSCLES as u16, link }), false)
            }
            HostMessage::Sensor(frame) => {
                let mut activation = [0.0f32; MUSCLES];
                let reply = ffi::with_static(|c| {
                    let mode = c.mode();
                    scenario::marker_tick_start();
                    let fault = c.tick_into(&frame, &mut activation);
                    mark_end(mode);
                    TickReply::of(c, frame.seq, fault, &activation, link)
                });
                let reply = reply.unwrap_or_else(|status| TickReply {
                    status,
                    output: CommandFrame::safe(frame.seq, None),
                    theta: None,
                    mode: Mode::Rest,
                    consolidated: false,
                    link,
                });
                (TargetMessage::Commands(reply), false)
            }
            HostMessage::Request(request) => {
                let ack = ffi::with_static(|c| {
                    let refused = c.request(request).err();
                    let status = if refused.is_some() { Status::ErrRequest } else { Status::Ok };
                    RequestAck { status, refused, mode: c.mode(), link }
                });
                match ack {
                    Ok(ack) => (TargetMessage::RequestAck(ack), false),
                    Err(status) => (not_ready(status), false),
                }
            }
            HostMessage::Query => match ffi::with_static(|c| Learned::of(c, link)) {
                Ok(learned) => (TargetMessage::Learned(learned), false),
                Err(status) => (not_ready(status), false),
            },
            HostMessage::Bye => (TargetMessage::ByeAck(link), true),
        }
    }

    #[cortex_m_rt::entry]
    fn main() -> ! {
        crate::semihosting::install_logger();
        let uart = Uart::init();
        hprintln!("rollover-m4f-pil: link on UART0, protocol version {}", wire::VERSION);
        let mut link = Link {
            decoder: Decoder::new(),
            last_seq: None,
            reply: [0; MAX_FRAME_BYTES],
            reply_len: 0,
            resent: 0,
        };
        loop {
            let byte = uart.read_byte();
            match link.decoder.push(byte) {
                None => {}
                Some(Err(e)) => {
                    let nack = TargetMessage::Nack(Nack { error: e.code(), link: link.stats() });
                    let mut out = [0u8; MAX_FRAME_BYTES];
                    if let Ok(n) = wire::encode(link.last_seq.unwrap_or(0), &nack, &mut out) {
                        uart.write(out.get(..n).unwrap_or(&[]));
                    }
                }
                Some(Ok(Frame { seq, message })) => {
                    if link.last_seq == Some(seq) {
                        link.resent = link.resent.wrapping_add(1);
                        uart.write(link.reply.get(..link.reply_len).unwrap_or(&[]));
                        continue;
                    }
                    let (reply, over) = answer(message, link.stats());
                    link.last_seq = Some(seq);
                    if let Ok(bytes) = link.keep(seq, &reply) {
                        uart.write(bytes);
                    }
                    if over {
                        debug::exit(debug::EXIT_SUCCESS);
                    }
                }
            }
        }
    }
}

#[cfg(not(target_os = "none"))]
fn main() {
    eprintln!(
        "rollover-m4f-pil is a Cortex-M4F image: build it with \
         `cargo build --release -p rollover-m4f --target thumbv7em-none-eabihf`"
    );
    std::process::exit(2);
}
