//! With the `sdp-clarabel` feature only: links the system BLAS/LAPACK (Debian's
//! libopenblas-dev) that clarabel's semidefinite cones call. `GCPOSE_LAPACK` names another
//! library if needed. The default build links no BLAS at all.

fn main() {
    println!("cargo:rerun-if-env-changed=GCPOSE_LAPACK");
    if std::env::var_os("CARGO_FEATURE_SDP_CLARABEL").is_none() {
        return;
    }
    let lib = std::env::var("GCPOSE_LAPACK").unwrap_or_else(|_| "openblas".to_string());
    println!("cargo:rustc-link-lib=dylib={lib}");
}
