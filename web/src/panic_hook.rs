//! A panic in the core reaches the page: the hook writes its message to the
//! console and hands it to the handler the page (or the worker) registered,
//! which shows it on the status line. Without it a panic is only the trap
//! "RuntimeError: unreachable", with no word of what failed.

use std::cell::RefCell;
use std::sync::Once;

use wasm_bindgen::prelude::*;

#[wasm_bindgen]
extern "C" {
    #[wasm_bindgen(js_namespace = console, js_name = error)]
    fn console_error(s: &str);
}

thread_local! {
    static HANDLER: RefCell<Option<js_sys::Function>> = const { RefCell::new(None) };
}

static HOOK: Once = Once::new();

/// The line a panic is reported as: `the core panicked: MESSAGE (at FILE:LINE)`.
pub fn panic_line(payload: &(dyn std::any::Any + Send), location: Option<(&str, u32)>) -> String {
    let msg = payload
        .downcast_ref::<&str>()
        .copied()
        .or_else(|| payload.downcast_ref::<String>().map(String::as_str))
        .unwrap_or("(no message)");
    match location {
        Some((file, line)) => format!("the core panicked: {msg} (at {file}:{line})"),
        None => format!("the core panicked: {msg}"),
    }
}

fn hook(info: &std::panic::PanicHookInfo<'_>) {
    let line = panic_line(
        info.payload(),
        info.location().map(|l| (l.file(), l.line())),
    );
    console_error(&line);
    HANDLER.with(|h| {
        if let Ok(h) = h.try_borrow()
            && let Some(f) = h.as_ref()
        {
            let _ = f.call1(&JsValue::NULL, &line.into());
        }
    });
}

/// Installs the panic hook (once) and sets the function it calls with the
/// panic's line (null: console only). Call it right after `init()`.
#[wasm_bindgen(js_name = onPanic)]
pub fn on_panic(handler: Option<js_sys::Function>) {
    HOOK.call_once(|| std::panic::set_hook(Box::new(hook)));
    HANDLER.with(|h| *h.borrow_mut() = handler);
}

/// Panics with `message`: what the browser test uses to check that a panic
/// reaches the console and the status line. Never called by the lab itself.
#[doc(hidden)]
#[wasm_bindgen(js_name = panicForTest)]
pub fn panic_for_test(message: &str) {
    panic!("{message}");
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The line names the message and where, for both payload types a panic carries.
    #[test]
    fn panic_line_names_message_and_place() {
        let s: &str = "index out of bounds";
        assert_eq!(
            panic_line(&s, Some(("core/src/x.rs", 12))),
            "the core panicked: index out of bounds (at core/src/x.rs:12)"
        );
        let owned = String::from("bad value 3");
        assert_eq!(panic_line(&owned, None), "the core panicked: bad value 3");
        assert_eq!(panic_line(&42_u8, None), "the core panicked: (no message)");
    }
}
