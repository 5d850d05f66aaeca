//! USB full speed on the OTG FS port (the Nucleo's user connector, CN13:
//! PA11 D−, PA12 D+): one composite device with
//! - interface 0: the WebUSB capability (embassy's `web_usb`: the BOS
//!   platform descriptor with the landing page, no endpoints);
//! - interface 1: the lab link, vendor class, bulk IN and OUT of 64 bytes,
//!   carrying [`Board::lab_receive`] / [`Board::lab_outgoing`] (the lab's
//!   WebUSB transport claims the first vendor-class interface with bulk
//!   endpoints: this one);
//! - interfaces 2 and 3: CDC-ACM, the serial device of
//!   `hw-bridge --backend serial:PATH`, carrying [`Board::daq_receive`] /
//!   [`Board::daq_outgoing`].
//!
//! The Microsoft OS 2.0 descriptor set gives interfaces 0 and 1 the
//! compatible ID `WINUSB` (and 1 a DeviceInterfaceGUID), so Windows binds
//! its own WinUSB driver and Chrome or Edge open the device with no driver
//! installed; CDC-ACM keeps the system's serial driver. Per function, not
//! for the whole device, or Windows would take the serial port too.
//!
//! [`Board::lab_receive`]: piezolab_firmware::Board::lab_receive
//! [`Board::lab_outgoing`]: piezolab_firmware::Board::lab_outgoing
//! [`Board::daq_receive`]: piezolab_firmware::Board::daq_receive
//! [`Board::daq_outgoing`]: piezolab_firmware::Board::daq_outgoing

use embassy_futures::join::join3;
use embassy_futures::select::select;
use embassy_stm32::peripherals::{PA11, PA12, USB_OTG_FS};
use embassy_stm32::{Peri, bind_interrupts, usb};
use embassy_time::Timer;
use embassy_usb::class::cdc_acm::{self, CdcAcmClass};
use embassy_usb::class::web_usb::{self, Url, WebUsb};
use embassy_usb::driver::{Endpoint, EndpointError, EndpointIn, EndpointOut};
use embassy_usb::msos::{self, windows_version};
use embassy_usb::types::InterfaceNumber;
use embassy_usb::{Builder, UsbVersion};
use piezolab_firmware::{Board, USB_VID, VENDOR_CLASS};
use static_cell::StaticCell;

use crate::sample_clock::{now_us, with_board};

/// Our product ID under pid.codes (the library's [`USB_VID`]). TO BE
/// REGISTERED (a pull request to pid.codes' registry) before any board
/// ships; until then it is only picked, and must be checked free there.
/// The lab does not filter on it: it asks for [`USB_VID`] with a
/// vendor-class interface.
pub const USB_PID: u16 = 0x9E20;
/// The lab, offered by Chrome as the landing page when the board is
/// plugged in.
const LANDING_PAGE: &str = "https://piezolab.github.io/";
/// The lab link's DeviceInterfaceGUID (random, version 4), for software
/// on Windows that finds WinUSB devices by interface GUID.
const DEVICE_INTERFACE_GUIDS: &[&str] = &["{D0C8EFD1-5A5D-4428-9D90-C97041BCC68B}"];
/// bRequest of the WebUSB GET_URL request.
const WEBUSB_VENDOR_CODE: u8 = 1;
/// bRequest of the MS OS 2.0 descriptor set request.
const MSOS_VENDOR_CODE: u8 = 2;
/// Full speed's largest bulk packet.
const PACKET: usize = 64;
/// How long a link waits before looking again when the board has nothing
/// to send, µs: well under USB full speed's 1 ms frame.
const IDLE_POLL_US: u64 = 250;

bind_interrupts!(struct Irqs {
    OTG_FS => usb::InterruptHandler<USB_OTG_FS>;
});

type Driver = usb::Driver<'static, USB_OTG_FS>;

/// Builds the device and runs it with its two links, forever. Runs in the
/// USB executor (below the sample clock, above thread mode).
#[embassy_executor::task]
pub async fn run(otg: Peri<'static, USB_OTG_FS>, dp: Peri<'static, PA12>, dm: Peri<'static, PA11>) {
    static EP_OUT: StaticCell<[u8; 512]> = StaticCell::new();
    static CONFIG_DESC: StaticCell<[u8; 256]> = StaticCell::new();
    static BOS_DESC: StaticCell<[u8; 256]> = StaticCell::new();
    static MSOS_DESC: StaticCell<[u8; 512]> = StaticCell::new();
    static CONTROL: StaticCell<[u8; 128]> = StaticCell::new();
    static WEBUSB: StaticCell<web_usb::State<'static>> = StaticCell::new();
    static WEBUSB_CONFIG: StaticCell<web_usb::Config<'static>> = StaticCell::new();
    static CDC: StaticCell<cdc_acm::State<'static>> = StaticCell::new();

    let mut otg_config = usb::Config::default();
    // The board is powered by the ST-LINK connector, not by this port:
    // the USB spec wants VBUS sensed on a self-powered device, but the
    // Nucleo's PA9 routing depends on solder bridges, so it stays off
    // (embassy's default for every board). A host that goes away is
    // caught by the board's own host watchdog instead.
    otg_config.vbus_detection = false;
    let driver = Driver::new_fs(otg, Irqs, dp, dm, EP_OUT.init([0; 512]), otg_config);
    // Below the sample clock (P0) and the time driver (P1).
    {
        use embassy_stm32::interrupt::{self, InterruptExt, Priority};
        interrupt::OTG_FS.set_priority(Priority::P2);
    }

    let mut config = embassy_usb::Config::new(USB_VID, USB_PID);
    config.manufacturer = Some("piezolab");
    config.product = Some("piezolab NUCLEO-H743ZI2");
    config.serial_number = Some(embassy_stm32::uid::uid_hex());
    config.max_power = 100;
    config.max_packet_size_0 = 64;
    // 2.1: the BOS descriptor (WebUSB, MS OS 2.0) needs it.
    config.bcd_usb = UsbVersion::TwoOne;
    // A composite device with interface association descriptors: the
    // class codes the IAD specification requires.
    config.composite_with_iads = true;
    config.device_class = 0xEF;
    config.device_sub_class = 0x02;
    config.device_protocol = 0x01;
    config.self_powered = true;

    let mut builder = Builder::new(
        driver,
        config,
        CONFIG_DESC.init([0; 256]),
        BOS_DESC.init([0; 256]),
        MSOS_DESC.init([0; 512]),
        CONTROL.init([0; 128]),
    );
    builder.msos_descriptor(windows_version::WIN8_1, MSOS_VENDOR_CODE);

    // Interface 0: the WebUSB capability and its GET_URL handler.
    let webusb_config = WEBUSB_CONFIG.init(web_usb::Config {
        max_packet_size: PACKET as u16,
        landing_url: Some(Url::new(LANDING_PAGE)),
        vendor_code: WEBUSB_VENDOR_CODE,
    });
    WebUsb::configure(
        &mut builder,
        WEBUSB.init(web_usb::State::new()),
        webusb_config,
    );
    // embassy's WebUsb leaves its interface without an MS OS function
    // subset: WinUSB for it too, or Windows lists an unknown device.
    {
        let w = builder.msos_writer();
        w.configuration(0);
        w.function(InterfaceNumber(0));
        w.function_feature(msos::CompatibleIdFeatureDescriptor::new("WINUSB", ""));
        w.end_function();
    }

    // Interface 1: the lab link.
    let (mut lab_in, mut lab_out) = {
        let mut func = builder.function(VENDOR_CLASS, 0x00, 0x00);
        func.msos_feature(msos::CompatibleIdFeatureDescriptor::new("WINUSB", ""));
        func.msos_feature(msos::RegistryPropertyFeatureDescriptor::new(
            "DeviceInterfaceGUIDs",
            msos::PropertyData::RegMultiSz(DEVICE_INTERFACE_GUIDS),
        ));
        let mut iface = func.interface();
        let mut alt = iface.alt_setting(VENDOR_CLASS, 0x00, 0x00, None);
        let ep_in = alt.endpoint_bulk_in(None, PACKET as u16);
        let ep_out = alt.endpoint_bulk_out(None, PACKET as u16);
        (ep_in, ep_out)
    };

    // Interfaces 2 and 3: CDC-ACM.
    let cdc = CdcAcmClass::new(&mut builder, CDC.init(cdc_acm::State::new()), PACKET as u16);
    let (mut daq_tx, mut daq_rx) = cdc.split();

    let mut device = builder.build();

    let lab = async {
        loop {
            lab_out.wait_enabled().await;
            let _ = select(
                receive(async |buf| lab_out.read(buf).await, Board::lab_receive),
                send(
                    async |bytes| lab_in.write(bytes).await,
                    Board::lab_outgoing,
                    Board::lab_consume,
                ),
            )
            .await;
            // The endpoint went away (cable, bus reset, the host
            // deconfigured us): a run trips, the session ends.
            with_board(Board::lab_closed);
        }
    };
    let daq = async {
        loop {
            daq_rx.wait_connection().await;
            let _ = select(
                receive(
                    async |buf| daq_rx.read_packet(buf).await,
                    Board::daq_receive,
                ),
                send(
                    async |bytes| daq_tx.write_packet(bytes).await,
                    Board::daq_outgoing,
                    Board::daq_consume,
                ),
            )
            .await;
        }
    };
    join3(device.run(), lab, daq).await;
}

/// Hands every packet that `read` gets to the board (`give`) until the
/// endpoint goes away (the host deconfigured the device or left).
async fn receive(
    mut read: impl AsyncFnMut(&mut [u8]) -> Result<usize, EndpointError>,
    give: fn(&mut Board, &[u8], u64),
) -> Result<(), EndpointError> {
    let mut buf = [0u8; PACKET];
    loop {
        let n = read(&mut buf).await?;
        let now = now_us();
        with_board(|b| give(b, &buf[..n], now));
    }
}

/// Sends what the board has waiting (`outgoing`), a packet at a time,
/// with `write` until the endpoint goes away. The bytes are copied out in
/// one critical section and consumed in another once sent: this task is
/// the only consumer, so nothing moves them in between. After a full
/// packet with nothing behind it, a zero-length packet ends the host's
/// transfer, so a host reading more than 64 bytes at a time gets them at
/// once.
async fn send(
    mut write: impl AsyncFnMut(&[u8]) -> Result<(), EndpointError>,
    outgoing: fn(&Board) -> &[u8],
    consume: fn(&mut Board, usize),
) -> Result<(), EndpointError> {
    let mut buf = [0u8; PACKET];
    let mut last_full = false;
    loop {
        let n = with_board(|b| {
            let out = outgoing(b);
            let n = out.len().min(PACKET);
            buf[..n].copy_from_slice(&out[..n]);
            n
        });
        if n == 0 && !last_full {
            Timer::after_micros(IDLE_POLL_US).await;
            continue;
        }
        write(&buf[..n]).await?;
        with_board(|b| consume(b, n));
        last_full = n == PACKET;
    }
}
