//! Named, reproducible random streams.
//!
//! Every consumer of randomness (environment resets, collector noise, dataset sampling, ...) takes
//! its own stream derived from the run seed and a name, so adding randomness in one place never
//! shifts the numbers drawn in another.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The generator used everywhere in tempdata: fast, portable, and identical on every platform.
pub type Rng = ChaCha8Rng;

/// SplitMix64 finaliser: a bijective mix that spreads nearby seeds far apart.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// FNV-1a hash of a stream name (stable across Rust versions, unlike `DefaultHasher`).
fn name_hash(name: &str) -> u64 {
    name.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0100_0000_01b3)
    })
}

/// The seed of stream `name` (optionally sub-indexed, e.g. per worker or per episode).
pub fn stream_seed(seed: u64, name: &str, index: u64) -> u64 {
    mix(mix(seed ^ name_hash(name)) ^ mix(index))
}

/// A generator for stream `name`, sub-stream `index`, of run seed `seed`.
pub fn stream(seed: u64, name: &str, index: u64) -> Rng {
    Rng::seed_from_u64(stream_seed(seed, name, index))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng as _;

    #[test]
    fn streams_are_reproducible_and_independent() {
        let a: Vec<u64> = (0..4)
            .map(|_| 0)
            .map(|_| stream(7, "env", 0).random())
            .collect();
        assert!(
            a.windows(2).all(|w| w[0] == w[1]),
            "same seed and name must give the same numbers"
        );
        let x: u64 = stream(7, "env", 0).random();
        let y: u64 = stream(7, "data", 0).random();
        let z: u64 = stream(7, "env", 1).random();
        let w: u64 = stream(8, "env", 0).random();
        assert!(x != y && x != z && x != w && y != z);
    }
}
