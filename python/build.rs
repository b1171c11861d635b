//! The extension links the libtorch of the `.venv` torch: its lib folder goes into the rpath,
//! as for the binaries (so `import articulate` needs no LD_LIBRARY_PATH).
fn main() {
    if let Ok(lib) = std::env::var("DEP_TCH_LIBTORCH_LIB") {
        println!("cargo:rustc-link-arg=-Wl,-rpath,{lib}");
    }
}
