//! Byte-level mutation of seed texts (the repository's `examples/` and generated
//! files): flips, inserted tokens that matter to TOML and JSON, deletions,
//! duplications and lines spliced from another seed.

use crate::rng::Rng;

/// Tokens worth inserting: syntax, extremes, control characters, a BOM.
const TOKENS: [&str; 24] = [
    "\"",
    "[",
    "]",
    "{",
    "}",
    "=",
    ",",
    "\n",
    "#",
    ".",
    "-",
    "e",
    "1e308",
    "nan",
    "inf",
    "-0",
    "99999999999999999999",
    "\u{1b}[31m",
    "\u{feff}",
    "\0",
    "[[reference.component]]\n",
    "[stage.bouc_wen]\n",
    "}}",
    "\"\"\"",
];

/// Mutates `bytes` in place by 1–4 random edits; `other` is another seed
/// for splices.
pub fn mutate(r: &mut Rng, bytes: &mut Vec<u8>, other: &[u8]) {
    let edits = 1 + r.below(4);
    for _ in 0..edits {
        let len = bytes.len();
        match r.below(7) {
            0 if len > 0 => {
                let i = r.below(len);
                bytes[i] ^= 1 << r.below(8);
            }
            1 if len > 0 => {
                let i = r.below(len);
                bytes[i] = r.below(256) as u8;
            }
            2 => {
                let i = r.below(len + 1);
                let t = r.pick(&TOKENS).as_bytes();
                bytes.splice(i..i, t.iter().copied());
            }
            3 if len > 0 => {
                let i = r.below(len);
                let n = 1 + r.below(16.min(len - i));
                bytes.drain(i..i + n);
            }
            4 if len > 0 => {
                let i = r.below(len);
                let n = 1 + r.below(64.min(len - i));
                let piece: Vec<u8> = bytes[i..i + n].to_vec();
                let j = r.below(len + 1);
                bytes.splice(j..j, piece);
            }
            5 if !other.is_empty() => {
                // A line of the other seed, at a line start of this one.
                let lines: Vec<&[u8]> = other.split(|&b| b == b'\n').collect();
                let line = *r.pick(&lines);
                let starts: Vec<usize> = std::iter::once(0)
                    .chain(
                        bytes
                            .iter()
                            .enumerate()
                            .filter(|(_, b)| **b == b'\n')
                            .map(|(i, _)| i + 1),
                    )
                    .collect();
                let at = *r.pick(&starts);
                let mut ins = line.to_vec();
                ins.push(b'\n');
                bytes.splice(at..at, ins);
            }
            _ if len > 0 => {
                // A number somewhere replaced by an extreme one.
                let start = r.below(len);
                if let Some(off) = bytes[start..].iter().position(u8::is_ascii_digit) {
                    let i = start + off;
                    let t = r.pick(&["1e308", "-1e308", "0", "1e-320", "2e154", "10000"]);
                    bytes.splice(i..i + 1, t.bytes());
                }
            }
            _ => bytes.extend_from_slice(r.pick(&TOKENS).as_bytes()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Mutation changes the text, deterministically for a seed.
    #[test]
    fn mutates_deterministically() {
        let seed = b"[run]\nduration_s = 0.01\n".to_vec();
        let (mut a, mut b) = (seed.clone(), seed.clone());
        mutate(&mut Rng::new(5), &mut a, b"[stage]\n");
        mutate(&mut Rng::new(5), &mut b, b"[stage]\n");
        assert_eq!(a, b);
        let changed = (0..50u64)
            .filter(|s| {
                let mut c = seed.clone();
                mutate(&mut Rng::new(*s), &mut c, b"x");
                c != seed
            })
            .count();
        assert!(changed > 40, "{changed}");
    }
}
