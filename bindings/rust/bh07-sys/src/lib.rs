//! Raw declarations of the bh07 C API, written by hand from `include/bh07.h` (ABI 1). Every
//! struct mirrors the header field for field (`#[repr(C)]`); the comments there are the contract.
//! Use the `bh07` crate for a safe interface.
#![allow(non_camel_case_types)]

use std::os::raw::{c_char, c_int, c_void};

pub type bh07_status = c_int;
pub const BH07_OK: bh07_status = 0;
pub const BH07_ERR_INVALID_ARGUMENT: bh07_status = 1;
pub const BH07_ERR_IO: bh07_status = 2;
pub const BH07_ERR_FORMAT: bh07_status = 3;
pub const BH07_ERR_UNSUPPORTED: bh07_status = 4;
pub const BH07_ERR_OUT_OF_MEMORY: bh07_status = 5;
pub const BH07_ERR_CAPACITY: bh07_status = 6;
pub const BH07_ERR_STATE: bh07_status = 7;
pub const BH07_ERR_INTERNAL: bh07_status = 8;
pub const BH07_ERR_NUMERIC: bh07_status = 9;
pub const BH07_ERR_NOT_FOUND: bh07_status = 10;

pub const BH07_ABI_VERSION: u32 = 1;
pub const BH07_POP_HELD: u32 = 1;
pub const BH07_POP_NEW_CHUNK: u32 = 2;
pub const BH07_PREFIX_AUTO: u32 = 0;
pub const BH07_PREFIX_INPAINT: u32 = 1;
pub const BH07_PREFIX_STITCH: u32 = 2;

#[repr(C)]
pub struct bh07_model {
    _private: [u8; 0],
}
#[repr(C)]
pub struct bh07_session {
    _private: [u8; 0],
}
#[repr(C)]
pub struct bh07_chunker {
    _private: [u8; 0],
}

pub type bh07_log_fn = Option<unsafe extern "C" fn(level: c_int, message: *const c_char, user: *mut c_void)>;

#[repr(C)]
pub struct bh07_model_params {
    pub struct_size: u32,
    pub use_mmap: u32,
    pub log: bh07_log_fn,
    pub log_user_data: *mut c_void,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
pub struct bh07_model_info {
    pub struct_size: u32,
    pub action_dim: u32,
    pub state_dim: u32,
    pub chunk_len: u32,
    pub n_latents: u32,
    pub latent_dim: u32,
    pub n_views: u32,
    pub n_frames: u32,
    pub image_size: u32,
    pub default_steps: u32,
    pub n_layers: u32,
    pub has_tokenizer: u32,
    pub n_params: u64,
    pub vocab_size: u32,
    pub max_text_tokens: u32,
    pub rtc_max_delay: u32,
    pub tubelet: u32,
}

#[repr(C)]
pub struct bh07_session_params {
    pub struct_size: u32,
    pub n_threads: i32,
    pub max_text_tokens: u32,
}

#[repr(C)]
pub struct bh07_image {
    pub struct_size: u32,
    pub view: u32,
    pub width: u32,
    pub height: u32,
    pub stride_bytes: u32,
    pub rgb: *const u8,
}

#[repr(C)]
pub struct bh07_sample_params {
    pub struct_size: u32,
    pub num_steps: u32,
    pub seed: u64,
    pub noise: *const f32,
    pub prefix: *const f32,
    pub prefix_len: u32,
}

#[repr(C)]
pub struct bh07_embodiment_info {
    pub struct_size: u32,
    pub name: *const c_char,
    pub state_dim: u32,
    pub action_dim: u32,
    pub state_slots: *const u32,
    pub action_slots: *const u32,
    pub state_modes: *const u8,
    pub action_modes: *const u8,
    pub state_lo: *const f32,
    pub state_hi: *const f32,
    pub action_lo: *const f32,
    pub action_hi: *const f32,
}

#[repr(C)]
pub struct bh07_chunk_telemetry {
    pub struct_size: u32,
    pub delay_estimate: u32,
    pub chunk: u64,
    pub start_tick: u64,
    pub buffered: u32,
    pub prefix_len: u32,
    pub consumed: u32,
    pub rewrites: u32,
    pub latency_ns: u64,
    pub underruns: u64,
    pub rows: *const f32,
}

pub type bh07_chunker_observe_fn =
    Option<unsafe extern "C" fn(session: *mut bh07_session, user: *mut c_void) -> bh07_status>;
pub type bh07_chunker_clock_fn = Option<unsafe extern "C" fn(user: *mut c_void) -> u64>;
pub type bh07_chunker_chunk_fn =
    Option<unsafe extern "C" fn(telemetry: *const bh07_chunk_telemetry, user: *mut c_void)>;

#[repr(C)]
pub struct bh07_chunker_params {
    pub struct_size: u32,
    pub refill_threshold: u32,
    pub control_period_ns: u64,
    pub max_delay: u32,
    pub latency_window: u32,
    pub num_steps: u32,
    pub native: u32,
    pub seed: u64,
    pub observe: bh07_chunker_observe_fn,
    pub observe_user_data: *mut c_void,
    pub clock: bh07_chunker_clock_fn,
    pub clock_user_data: *mut c_void,
    pub on_chunk: bh07_chunker_chunk_fn,
    pub on_chunk_user_data: *mut c_void,
    pub prefix_mode: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Default)]
pub struct bh07_chunker_stats {
    pub struct_size: u32,
    pub delay_estimate: u32,
    pub ticks: u64,
    pub chunks: u64,
    pub underruns: u64,
    pub startup_pops: u64,
    pub failed_cycles: u64,
    pub rewrites: u64,
    pub last_failure: u32,
    pub width: u32,
}

extern "C" {
    pub fn bh07_abi_version() -> u32;
    pub fn bh07_version_string() -> *const c_char;
    pub fn bh07_status_string(status: bh07_status) -> *const c_char;
    pub fn bh07_last_error() -> *const c_char;
    pub fn bh07_kernel_path() -> *const c_char;

    pub fn bh07_model_params_init(params: *mut bh07_model_params);
    pub fn bh07_model_load(
        path: *const c_char,
        params: *const bh07_model_params,
        out: *mut *mut bh07_model,
    ) -> bh07_status;
    pub fn bh07_model_free(model: *mut bh07_model);
    pub fn bh07_model_get_info(model: *const bh07_model, out: *mut bh07_model_info) -> bh07_status;

    pub fn bh07_session_params_init(params: *mut bh07_session_params);
    pub fn bh07_session_create(
        model: *const bh07_model,
        params: *const bh07_session_params,
        out: *mut *mut bh07_session,
    ) -> bh07_status;
    pub fn bh07_session_free(session: *mut bh07_session);
    pub fn bh07_session_last_error(session: *const bh07_session) -> *const c_char;

    pub fn bh07_context_reset(session: *mut bh07_session) -> bh07_status;
    pub fn bh07_context_push_tokens(session: *mut bh07_session, ids: *const i32, n: usize) -> bh07_status;
    pub fn bh07_context_push_text(session: *mut bh07_session, utf8: *const c_char) -> bh07_status;
    pub fn bh07_context_push_image(session: *mut bh07_session, image: *const bh07_image) -> bh07_status;
    pub fn bh07_context_push_state(session: *mut bh07_session, state: *const f32, n: usize) -> bh07_status;
    pub fn bh07_forward_latents(session: *mut bh07_session) -> bh07_status;
    pub fn bh07_get_latents(session: *const bh07_session, out: *mut f32, n: usize) -> bh07_status;
    pub fn bh07_sample_params_init(params: *mut bh07_sample_params);
    pub fn bh07_sample_actions(
        session: *mut bh07_session,
        params: *const bh07_sample_params,
        out: *mut f32,
        n: usize,
    ) -> bh07_status;

    pub fn bh07_model_n_embodiments(model: *const bh07_model) -> u32;
    pub fn bh07_model_get_embodiment(
        model: *const bh07_model,
        index: u32,
        out: *mut bh07_embodiment_info,
    ) -> bh07_status;
    pub fn bh07_model_find_embodiment(model: *const bh07_model, name: *const c_char, out: *mut u32) -> bh07_status;
    pub fn bh07_session_set_embodiment(session: *mut bh07_session, name: *const c_char) -> bh07_status;
    pub fn bh07_context_push_native_state(session: *mut bh07_session, state: *const f32, n: usize) -> bh07_status;
    pub fn bh07_sample_native_actions(
        session: *mut bh07_session,
        params: *const bh07_sample_params,
        out: *mut f32,
        n: usize,
    ) -> bh07_status;

    pub fn bh07_chunker_params_init(params: *mut bh07_chunker_params);
    pub fn bh07_chunker_create(
        session: *mut bh07_session,
        params: *const bh07_chunker_params,
        out: *mut *mut bh07_chunker,
    ) -> bh07_status;
    pub fn bh07_chunker_free(chunker: *mut bh07_chunker);
    pub fn bh07_chunker_pop(chunker: *mut bh07_chunker, action: *mut f32, n: usize, flags: *mut u32) -> bh07_status;
    pub fn bh07_chunker_step(chunker: *mut bh07_chunker, ran: *mut c_int) -> bh07_status;
    pub fn bh07_chunker_start(chunker: *mut bh07_chunker) -> bh07_status;
    pub fn bh07_chunker_stop(chunker: *mut bh07_chunker);
    pub fn bh07_chunker_get_stats(chunker: *const bh07_chunker, out: *mut bh07_chunker_stats) -> bh07_status;
}

#[cfg(test)]
mod tests {
    use super::*;
    // The struct layouts the header fixes (x86-64 and aarch64, LP64).
    #[test]
    fn layouts_match_the_header() {
        assert_eq!(std::mem::size_of::<bh07_model_info>(), 72);
        assert_eq!(std::mem::size_of::<bh07_image>(), 32);
        assert_eq!(std::mem::size_of::<bh07_sample_params>(), 40);
        assert_eq!(std::mem::size_of::<bh07_chunker_params>(), 96);
        assert_eq!(std::mem::size_of::<bh07_chunker_stats>(), 64);
        assert_eq!(std::mem::size_of::<bh07_chunk_telemetry>(), 64);
        assert_eq!(std::mem::size_of::<bh07_embodiment_info>(), 88);
        assert_eq!(unsafe { bh07_abi_version() }, BH07_ABI_VERSION);
    }
}
