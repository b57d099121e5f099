// Links libbh07: from $BH07_LIB_DIR when set (a build tree or an install prefix's lib), else
// wherever the linker looks (an installed library).
fn main() {
    println!("cargo:rerun-if-env-changed=BH07_LIB_DIR");
    if let Ok(dir) = std::env::var("BH07_LIB_DIR") {
        println!("cargo:rustc-link-search=native={}", dir);
    }
    println!("cargo:rustc-link-lib=dylib=bh07");
}
