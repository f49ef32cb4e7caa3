//! Links the system BLAS/LAPACK (Debian's libopenblas-dev) that clarabel's semidefinite cones
//! call. `.ci/run` installs the package; `GCPOSE_LAPACK` names another library if needed.

fn main() {
    let lib = std::env::var("GCPOSE_LAPACK").unwrap_or_else(|_| "openblas".to_string());
    println!("cargo:rerun-if-env-changed=GCPOSE_LAPACK");
    println!("cargo:rustc-link-lib=dylib={lib}");
}
