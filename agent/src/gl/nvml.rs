//! NVIDIA's management library, loaded when the agent runs (`libnvidia-ml.so.1`, installed
//! with NVIDIA's driver), never linked: the agent builds and runs without it. Only the highest
//! graphics clock is read from it; sysfs says nothing about clocks for NVIDIA's kernel driver.

use std::ffi::{c_char, c_int, c_uint, c_void, CStr, CString};

use libloading::{Library, Symbol};

#[cfg(windows)]
const LIBRARY: &str = "nvml.dll";
#[cfg(not(windows))]
const LIBRARY: &str = "libnvidia-ml.so.1";

type NvmlReturn = c_int;
type NvmlDevice = *mut c_void;
const NVML_SUCCESS: NvmlReturn = 0;
/// `NVML_CLOCK_GRAPHICS` of `nvmlClockType_t`.
const NVML_CLOCK_GRAPHICS: c_uint = 0;

type InitFn = unsafe extern "C" fn() -> NvmlReturn;
type ShutdownFn = unsafe extern "C" fn() -> NvmlReturn;
type ErrorStringFn = unsafe extern "C" fn(NvmlReturn) -> *const c_char;
type CountFn = unsafe extern "C" fn(*mut c_uint) -> NvmlReturn;
type ByIndexFn = unsafe extern "C" fn(c_uint, *mut NvmlDevice) -> NvmlReturn;
type ByBusIdFn = unsafe extern "C" fn(*const c_char, *mut NvmlDevice) -> NvmlReturn;
type MaxClockFn = unsafe extern "C" fn(NvmlDevice, c_uint, *mut c_uint) -> NvmlReturn;

/// The highest graphics clock, MHz, of the NVIDIA GPU at PCI address `bus_id`
/// (`0000:01:00.0`), or of the only NVIDIA GPU when no address is known (with several, which
/// one ran the benchmark cannot be told: an error).
pub fn max_graphics_clock_mhz(bus_id: Option<&str>) -> Result<u32, String> {
    // SAFETY: loading NVML runs no initialiser with preconditions; it is only used through
    // the symbols below, with the signatures of NVIDIA's nvml.h.
    let lib = unsafe { Library::new(LIBRARY) }.map_err(|e| format!("{LIBRARY}: {e}"))?;
    // SAFETY: the types are those of nvml.h for these names.
    let (init, shutdown) = unsafe {
        (
            symbol::<InitFn>(&lib, b"nvmlInit_v2\0")?,
            symbol::<ShutdownFn>(&lib, b"nvmlShutdown\0")?,
        )
    };
    let error_string = unsafe { symbol::<ErrorStringFn>(&lib, b"nvmlErrorString\0") }.ok();
    let check = |what: &str, code: NvmlReturn| -> Result<(), String> {
        if code == NVML_SUCCESS {
            return Ok(());
        }
        let text = error_string
            .as_ref()
            // SAFETY: nvmlErrorString returns a static NUL-terminated string (or null).
            .map(|f| unsafe { f(code) })
            .filter(|p| !p.is_null())
            // SAFETY: non-null, NUL-terminated, static.
            .map(|p| unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned())
            .unwrap_or_else(|| format!("error {code}"));
        Err(format!("{what}: {text}"))
    };
    // SAFETY: nvmlInit_v2 takes no arguments.
    check("nvmlInit_v2", unsafe { init() })?;
    let result = (|| {
        let mut device: NvmlDevice = std::ptr::null_mut();
        match bus_id {
            Some(bus) => {
                let bus = CString::new(bus).map_err(|e| e.to_string())?;
                // SAFETY: the signature of nvml.h.
                let by_bus =
                    unsafe { symbol::<ByBusIdFn>(&lib, b"nvmlDeviceGetHandleByPciBusId_v2\0")? };
                // SAFETY: a NUL-terminated address and a pointer to one handle.
                check("nvmlDeviceGetHandleByPciBusId_v2", unsafe {
                    by_bus(bus.as_ptr(), &mut device)
                })?;
            }
            None => {
                // SAFETY: the signatures of nvml.h.
                let (count, by_index) = unsafe {
                    (
                        symbol::<CountFn>(&lib, b"nvmlDeviceGetCount_v2\0")?,
                        symbol::<ByIndexFn>(&lib, b"nvmlDeviceGetHandleByIndex_v2\0")?,
                    )
                };
                let mut n: c_uint = 0;
                // SAFETY: a pointer to one count.
                check("nvmlDeviceGetCount_v2", unsafe { count(&mut n) })?;
                if n != 1 {
                    return Err(format!(
                        "{n} NVIDIA devices and no PCI address to tell which one ran"
                    ));
                }
                // SAFETY: index 0 exists (the count is 1); a pointer to one handle.
                check("nvmlDeviceGetHandleByIndex_v2", unsafe {
                    by_index(0, &mut device)
                })?;
            }
        }
        // SAFETY: the signature of nvml.h.
        let max_clock = unsafe { symbol::<MaxClockFn>(&lib, b"nvmlDeviceGetMaxClockInfo\0")? };
        let mut mhz: c_uint = 0;
        // SAFETY: a handle NVML gave, a valid clock type, a pointer to one value.
        check("nvmlDeviceGetMaxClockInfo", unsafe {
            max_clock(device, NVML_CLOCK_GRAPHICS, &mut mhz)
        })?;
        if mhz == 0 {
            return Err("nvmlDeviceGetMaxClockInfo gave 0 MHz".to_owned());
        }
        Ok(mhz)
    })();
    // SAFETY: balanced with the successful nvmlInit_v2 above.
    let _ = unsafe { shutdown() };
    result
}

/// # Safety
/// `T` must be the function type of symbol `name` (NUL-terminated).
unsafe fn symbol<'a, T>(lib: &'a Library, name: &[u8]) -> Result<Symbol<'a, T>, String> {
    // SAFETY: the caller vouches for the type.
    unsafe { lib.get::<T>(name) }.map_err(|e| {
        let shown = String::from_utf8_lossy(name.strip_suffix(b"\0").unwrap_or(name)).into_owned();
        format!("{shown}: {e}")
    })
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_machine_without_nvml_gives_an_error_not_a_panic() {
        // Where NVIDIA's driver is installed this reads a real clock instead; both are fine.
        match super::max_graphics_clock_mhz(Some("0000:ff:1f.7")) {
            Ok(mhz) => assert!(mhz > 0),
            Err(e) => assert!(!e.is_empty()),
        }
    }
}
