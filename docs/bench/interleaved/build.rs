// FFTW's single-precision library and its threads library, as Debian's
// libfftw3-dev installs them.
fn main() {
    println!("cargo:rustc-link-lib=fftw3f_threads");
    println!("cargo:rustc-link-lib=fftw3f");
}
