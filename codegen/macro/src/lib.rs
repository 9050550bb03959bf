//! `gmodel!("models/golfer6.gmodel")`: expands to the module `codegen` emits
//! for the model (path relative to the calling crate's `Cargo.toml`), the same
//! code the `models` crate's build.rs produces.
//!
//! A thin shell over [`codegen::generate`]. Each file the model reads is also
//! pulled in with `include_bytes!`, so cargo rebuilds the caller when the model
//! or anything it includes changes. A model error becomes a `compile_error!`
//! carrying the model's `PATH:LINE:COL: error: ...` lines; the macro never
//! panics.

use proc_macro::TokenStream;
use quote::quote;

/// Expands to `pub mod <file stem> { ... }` with the model's equations.
#[proc_macro]
pub fn gmodel(input: TokenStream) -> TokenStream {
    let lit = syn::parse_macro_input!(input as syn::LitStr);
    let base = std::env::var("CARGO_MANIFEST_DIR").unwrap_or_default();
    expand(&lit, std::path::Path::new(&base)).into()
}

/// The expansion for a path literal, relative to `base`.
fn expand(lit: &syn::LitStr, base: &std::path::Path) -> proc_macro2::TokenStream {
    let path = base.join(lit.value());
    match codegen::generate(&path, None) {
        Ok(g) => {
            let tracked = g.sources.iter().map(|s| {
                let p = s.display().to_string();
                quote!(const _: &[u8] = include_bytes!(#p);)
            });
            let tokens = g.tokens;
            quote!(#(#tracked)* #tokens)
        }
        Err(e) => syn::Error::new(lit.span(), e.to_string()).to_compile_error(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_model_error_becomes_a_located_compile_error() {
        let dir = std::env::temp_dir().join(format!("gmodel-macro-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("bad.gmodel"), "newtonian N\nframes TILT\nsimprot(N, TLT, 1, 20 deg)\n").unwrap();
        let lit = syn::LitStr::new("bad.gmodel", proc_macro2::Span::call_site());
        let out = expand(&lit, &dir).to_string();
        assert!(out.starts_with(":: core :: compile_error !") || out.contains("compile_error"), "{out}");
        assert!(out.contains("bad.gmodel:3:12: error: unknown frame `TLT`; did you mean `TILT`?"), "{out}");
    }
}
