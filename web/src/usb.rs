//! The lab's WebUSB road to a piezolab board, and the board itself for
//! the test double.
//!
//! - [`UsbLink`]: the transport. The board's vendor-class interface
//!   carries the lab protocol (the same frames as `hw-bridge serve`'s
//!   WebSocket), framed for a byte stream by core's `protocol::stream`;
//!   this end frames what the page sends and hands back each complete
//!   frame it receives, so that `www/js/bridge.js` runs the very same
//!   client over it as over the WebSocket.
//! - [`BoardSim`]: the board's firmware logic (`piezolab-firmware`) with
//!   the simulated stage, for the headless browser test, whose stand-in
//!   for `navigator.usb` hands the transport's bytes to it: the real
//!   transport, protocol and firmware logic meet in CI with no board.
//!
//! Chrome and Edge have WebUSB; Firefox and Safari do not
//! ([`crate::usb_available`], in both modules, tells the page, which
//! points to hw-bridge instead).

use std::cell::RefCell;
use std::rc::Rc;

use js_sys::{Array, Promise, Uint8Array};
use piezolab_core::experiment::DEFAULT_RUN;
use piezolab_core::protocol::device::Encoding;
use piezolab_core::protocol::stream::{self, StreamDecoder};
use piezolab_core::stage::{self, StageConfig};
use piezolab_firmware::{Board, BoardFacts, MAX_FRAME, USB_VID, VENDOR_CLASS};
use wasm_bindgen::JsCast;
use wasm_bindgen::prelude::*;
use web_sys::{
    UsbDevice, UsbDeviceFilter, UsbDeviceRequestOptions, UsbDirection, UsbEndpointType,
    UsbInTransferResult, UsbTransferStatus,
};

/// Bytes asked of one IN transfer: it ends early at the board's first
/// short packet, so this only bounds a burst.
const IN_TRANSFER: u32 = 16 * 1024;

fn err(msg: impl AsRef<str>) -> JsValue {
    js_sys::Error::new(msg.as_ref()).into()
}

struct Inner {
    device: UsbDevice,
    interface: u8,
    ep_in: u8,
    ep_out: u8,
    rx: StreamDecoder,
}

/// An open board on the WebUSB vendor interface.
#[wasm_bindgen]
pub struct UsbLink {
    inner: Rc<RefCell<Inner>>,
    name: String,
}

/// Asks the user to choose a board (call it from a click: the browser
/// shows its chooser only for a user gesture), opens it and claims its
/// vendor interface. Resolves with a [`UsbLink`]; rejects with an Error
/// whose message says what failed (no board chosen, no vendor interface,
/// the interface taken by another program).
#[wasm_bindgen(js_name = requestBoard)]
pub fn request_board() -> Result<Promise, JsValue> {
    if !crate::usb_available() {
        return Err(err("this browser has no WebUSB"));
    }
    let usb = web_sys::window()
        .ok_or_else(|| err("no window"))?
        .navigator()
        .usb();
    let filter = UsbDeviceFilter::new();
    filter.set_vendor_id(USB_VID);
    filter.set_class_code(VENDOR_CLASS);
    // Called now, inside the click: the chooser needs the gesture.
    let chosen = usb.request_device(&UsbDeviceRequestOptions::new(&[filter]));
    Ok(js_sys::futures::future_to_promise(async move {
        let device: UsbDevice = chosen.await.map_err(|e| {
            err(format!(
                "no board was chosen ({})",
                e.as_string()
                    .unwrap_or_else(|| js_sys::Error::from(e).message().into())
            ))
        })?;
        device
            .open()
            .await
            .map_err(|_| err("the board could not be opened (another program may hold it)"))?;
        if device.configuration().is_none() {
            device.select_configuration(1).await?;
        }
        let (interface, ep_in, ep_out) = find_vendor_interface(&device)?;
        device.claim_interface(interface).await.map_err(|_| {
            err("the board's vendor interface is taken (another tab or program has it)")
        })?;
        let name = device.product_name().unwrap_or_else(|| {
            format!("USB {:04x}:{:04x}", device.vendor_id(), device.product_id())
        });
        let link = UsbLink {
            inner: Rc::new(RefCell::new(Inner {
                device,
                interface,
                ep_in,
                ep_out,
                // Frames from the board are the lab protocol's; its own
                // limit bounds what this end buffers.
                rx: StreamDecoder::new(piezolab_core::protocol::lab::MAX_FRAME),
            })),
            name,
        };
        Ok(link.into())
    }))
}

/// The vendor-class interface and its bulk IN and OUT endpoints.
fn find_vendor_interface(device: &UsbDevice) -> Result<(u8, u8, u8), JsValue> {
    let config = device
        .configuration()
        .ok_or_else(|| err("the board has no configuration"))?;
    for iface in config.interfaces().iter() {
        let alt = iface.alternate();
        if alt.interface_class() != VENDOR_CLASS {
            continue;
        }
        let (mut ep_in, mut ep_out) = (None, None);
        for ep in alt.endpoints().iter() {
            if ep.type_() != UsbEndpointType::Bulk {
                continue;
            }
            match ep.direction() {
                UsbDirection::In => ep_in = Some(ep.endpoint_number()),
                UsbDirection::Out => ep_out = Some(ep.endpoint_number()),
                _ => {}
            }
        }
        if let (Some(i), Some(o)) = (ep_in, ep_out) {
            return Ok((iface.interface_number(), i, o));
        }
    }
    Err(err(
        "this USB device has no vendor interface with bulk endpoints: not a piezolab board",
    ))
}

#[wasm_bindgen]
impl UsbLink {
    /// The board's product name (or its USB ids).
    #[wasm_bindgen(getter)]
    pub fn name(&self) -> String {
        self.name.clone()
    }

    /// Sends one lab frame (as `encodeClient` made it), framed for the
    /// stream. Resolves when the board took it.
    pub fn send(&self, frame: &[u8]) -> Result<Promise, JsValue> {
        let mut wire = Vec::with_capacity(stream::framed_len(frame.len()));
        stream::encode(frame, &mut wire);
        let (device, ep) = {
            let i = self.inner.borrow();
            (i.device.clone(), i.ep_out)
        };
        let out = device.transfer_out_with_u8_slice(ep, &wire)?;
        Ok(js_sys::futures::future_to_promise(async move {
            out.await
                .map_err(|_| err("the board did not take a frame: it was unplugged or reset"))?;
            Ok(JsValue::UNDEFINED)
        }))
    }

    /// Waits for bytes from the board and resolves with the frames they
    /// complete: an Array of `Uint8Array` lab frames, or of Errors for
    /// frames that arrived damaged (the stream is back in step after
    /// each). Rejects when the board is gone.
    pub fn receive(&self) -> Promise {
        let inner = self.inner.clone();
        js_sys::futures::future_to_promise(async move {
            let (device, ep) = {
                let i = inner.borrow();
                (i.device.clone(), i.ep_in)
            };
            let r: UsbInTransferResult = device
                .transfer_in(ep, IN_TRANSFER)
                .await
                .map_err(|_| err("the board is gone: it was unplugged or reset"))?;
            if r.status() != UsbTransferStatus::Ok {
                // A stalled endpoint: clear it and say so; the next call reads again.
                let _ = device.clear_halt(UsbDirection::In, ep).await;
                return Err(err("the board stalled its IN endpoint"));
            }
            let frames = Array::new();
            if let Some(view) = r.data() {
                let bytes = Uint8Array::new_with_byte_offset_and_length(
                    &view.buffer(),
                    view.byte_offset() as u32,
                    view.byte_length() as u32,
                )
                .to_vec();
                inner.borrow_mut().rx.feed(&bytes, |f| match f {
                    Ok(frame) => {
                        frames.push(&Uint8Array::from(frame));
                    }
                    Err(e) => {
                        frames.push(&err(format!("a frame from the board was damaged: {e}")));
                    }
                });
            }
            Ok(frames.into())
        })
    }

    /// Releases the interface and closes the device (nothing to wait for
    /// if it is gone already).
    pub fn close(&self) -> Promise {
        let inner = self.inner.clone();
        js_sys::futures::future_to_promise(async move {
            let (device, iface) = {
                let i = inner.borrow();
                (i.device.clone(), i.interface)
            };
            let _ = device.release_interface(iface).await;
            let _ = device.close().await;
            Ok(JsValue::UNDEFINED)
        })
    }

    /// True for the device of this link (a `disconnect` event's `device`).
    #[wasm_bindgen(js_name = isDevice)]
    pub fn is_device(&self, device: &JsValue) -> bool {
        let inner = self.inner.borrow();
        js_sys::Object::is(inner.device.unchecked_ref::<JsValue>(), device)
    }
}

/// The board's firmware logic with a simulated PS1H80 behind it, for the
/// WebUSB test double: bytes in, bytes out, a clock the caller runs. Each
/// run uses its experiment's own simulated stage (`Board::simulated`).
#[wasm_bindgen]
pub struct BoardSim {
    board: Board,
}

#[wasm_bindgen]
impl BoardSim {
    /// A simulated board at rest.
    #[wasm_bindgen(constructor)]
    pub fn new() -> Result<BoardSim, JsValue> {
        let stage = stage::build(&StageConfig::default(), DEFAULT_RUN.sample_time_s)
            .map_err(|e| err(e.to_string()))?;
        let facts = BoardFacts {
            name: "board-sim:ps1h80",
            caps: piezolab_device_side::sim_caps(Encoding::F64, 10_000),
        };
        Ok(BoardSim {
            board: Board::simulated(stage, facts, crate::parse),
        })
    }

    /// Bytes from the host (the vendor OUT endpoint), at `now_us`.
    pub fn receive(&mut self, bytes: &[u8], now_us: f64) {
        self.board.lab_receive(bytes, now_us as u64);
        self.board.service(now_us as u64);
    }

    /// Takes the bytes waiting for the vendor IN endpoint (at most `max`).
    pub fn outgoing(&mut self, max: usize) -> Vec<u8> {
        let n = self.board.lab_outgoing().len().min(max);
        let out = self.board.lab_outgoing()[..n].to_vec();
        self.board.lab_consume(n);
        out
    }

    /// The sample clock up to `now_us`: every tick due since the last
    /// call, at the board's current period (at most `max_ticks`, so a tab
    /// that slept does not stall the page), with the thread-mode work
    /// between ticks as the firmware does it. Returns the board time the
    /// clock reached, µs.
    pub fn advance(&mut self, from_us: f64, now_us: f64, max_ticks: u32) -> f64 {
        let mut t = from_us;
        for i in 0..max_ticks {
            let period_us = f64::from(self.board.tick_period_ns()) / 1000.0;
            if t + period_us > now_us {
                break;
            }
            t += period_us;
            self.board.tick(t as u64);
            if i % 16 == 15 {
                self.board.service(t as u64);
            }
        }
        self.board.service(t as u64);
        t
    }

    /// The host went away (the page closed the device, or the cable).
    pub fn closed(&mut self) {
        self.board.lab_closed();
    }

    /// `idle`, `run`, `daq` or `busy`.
    #[wasm_bindgen(getter)]
    pub fn mode(&self) -> String {
        self.board.mode().into()
    }

    /// The output on the stage, V.
    #[wasm_bindgen(getter, js_name = outputV)]
    pub fn output_v(&self) -> f64 {
        self.board.output_v()
    }

    /// The largest lab frame the board takes, bytes.
    #[wasm_bindgen(getter, js_name = maxFrame)]
    pub fn max_frame(&self) -> usize {
        MAX_FRAME
    }
}
