//! A stable 128-bit hash (FNV-1a) for cache keys and file checksums.
//!
//! Stable means the same bytes give the same number in every build of every
//! version of this crate (unlike `std`'s `DefaultHasher`), so a key written
//! into a manifest today is found tomorrow. It is not cryptographic: the cache
//! guards against stale and accidentally damaged entries, not against someone
//! who can write to it (see the crate docs).

/// FNV-1a over 128 bits, fed in parts framed by their lengths so that
/// `("ab", "c")` and `("a", "bc")` differ.
#[derive(Clone, Debug)]
pub(crate) struct Hasher128(u128);

const OFFSET: u128 = 0x6c62_272e_07bb_0142_62b8_2175_6295_c58d;
const PRIME: u128 = 0x0000_0000_0100_0000_0000_0000_0000_013b;

impl Hasher128 {
    /// A hasher with nothing fed yet.
    pub(crate) fn new() -> Hasher128 {
        Hasher128(OFFSET)
    }

    fn bytes(&mut self, bytes: &[u8]) {
        let mut h = self.0;
        for &b in bytes {
            h ^= u128::from(b);
            h = h.wrapping_mul(PRIME);
        }
        self.0 = h;
    }

    /// Feeds one part: its length, then its bytes.
    pub(crate) fn part(&mut self, bytes: &[u8]) -> &mut Hasher128 {
        self.bytes(&(bytes.len() as u64).to_le_bytes());
        self.bytes(bytes);
        self
    }

    /// The hash as 32 lowercase hex digits.
    pub(crate) fn hex(&self) -> String {
        format!("{:032x}", self.0)
    }
}

/// The hash of one byte string, as 32 hex digits.
pub(crate) fn hex_of(bytes: &[u8]) -> String {
    Hasher128::new().part(bytes).hex()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn framed_and_stable() {
        let ab_c = Hasher128::new().part(b"ab").part(b"c").hex();
        let a_bc = Hasher128::new().part(b"a").part(b"bc").hex();
        assert_ne!(ab_c, a_bc);
        assert_eq!(ab_c.len(), 32);
        // Fixed values (checked against an independent FNV-1a 128): keys
        // written into manifests must not drift between builds.
        assert_eq!(hex_of(b""), "9d30c1f78465995be47dda5e4e4e77ed");
        assert_eq!(hex_of(b"gsim"), "7ceb2fa38834002fe20a3d11a36b3441");
    }
}
