// FFTW's single-precision library, as Debian's libfftw3-dev installs it.
fn main() {
    println!("cargo:rustc-link-lib=fftw3f");
}
