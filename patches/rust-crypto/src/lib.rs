//! rust-crypto 0.2's `Digest` API (`new`, `input`, `result_str`) for MD5 and
//! SHA-1, the only items ipopt-sys's build script uses.

pub mod digest {
    /// A hash being computed: feed bytes, read the lowercase hex digest.
    pub trait Digest {
        fn input(&mut self, bytes: &[u8]);
        fn result_str(&mut self) -> String;
    }

    pub(crate) fn hex(bytes: &[u8]) -> String {
        bytes.iter().map(|b| format!("{b:02x}")).collect()
    }
}

macro_rules! hasher {
    ($module:ident, $name:ident, $inner:ty) => {
        pub mod $module {
            use ::md5::Digest as _;
            #[derive(Clone, Default)]
            pub struct $name(Option<$inner>);
            impl $name {
                pub fn new() -> Self {
                    Self(Some(<$inner>::new()))
                }
            }
            impl crate::digest::Digest for $name {
                fn input(&mut self, bytes: &[u8]) {
                    self.0.get_or_insert_with(<$inner>::new).update(bytes);
                }
                fn result_str(&mut self) -> String {
                    let digest = self.0.take().unwrap_or_default().finalize();
                    crate::digest::hex(&digest)
                }
            }
        }
    };
}

hasher!(md5, Md5, ::md5::Md5);
hasher!(sha1, Sha1, ::sha1::Sha1);

#[cfg(test)]
mod tests {
    use super::digest::Digest;

    #[test]
    fn known_digests() {
        let mut md5 = super::md5::Md5::new();
        md5.input(b"abc");
        assert_eq!(md5.result_str(), "900150983cd24fb0d6963f7d28e17f72");
        let mut sha1 = super::sha1::Sha1::new();
        sha1.input(b"ab");
        sha1.input(b"c");
        assert_eq!(
            sha1.result_str(),
            "a9993e364706816aba3e25717850c26c9cd0d89d"
        );
    }
}
