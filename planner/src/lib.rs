pub use ipopt_sys as _probe;
