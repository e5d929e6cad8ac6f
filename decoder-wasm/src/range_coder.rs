//! Adaptive binary range coding of integer residuals (SPEC §3.3).
//!
//! The coder is LZMA's (Igor Pavlov's LZMA SDK, `lzma-specification.txt`): 32-bit range,
//! 11-bit probabilities adapted by 1/32 of the error after each bit. A residual is binarised
//! as zero flag, sign, bit length in unary, then the bits below the leading one, each with its
//! own adaptive probability; every probability lives in a context chosen by the caller from
//! what both sides already know (the size of the same track's previous residual), so calm and
//! busy trajectories get separate statistics. Deflate's static Huffman codes cannot adapt that
//! way; on particle data this saves about a quarter of the bytes.

use crate::error::{Error, Result};
use crate::format::POSITION_MODELS;
use crate::transform::QuantTransform;

/// Bits of a probability (SPEC §3.3).
const PROB_BITS: u32 = 11;
/// Probability of a zero bit before any adaptation: one half.
const PROB_INIT: u16 = 1 << (PROB_BITS - 1);
/// Adaptation speed: a probability moves 1/32 of the way after each bit.
const MOVE_BITS: u32 = 5;
/// Range below which the coder renormalises.
const TOP: u32 = 1 << 24;
/// Longest bit length of a residual magnitude (magnitudes below 2^40).
pub const MAX_MAGNITUDE_BITS: usize = 40;
/// Context classes per residual track: the bit length of the previous residual, capped.
pub const CONTEXT_CLASSES: usize = 12;

/// The adaptive models of one frame block (SPEC §11): one per transform component and one
/// per UN axis, each with the previous residual of every track for its context.
#[derive(Clone, Debug)]
pub struct BlockModels {
    /// Transform components, in [`QuantTransform::components`] order.
    pub transform: [ResidualModel; QuantTransform::COMPONENTS],
    /// UN position axes, indexed by [`crate::format::Predictor::position_model`]: residuals of different
    /// predictors have different spreads.
    pub position: [ResidualModel; POSITION_MODELS],
    /// Previous residual of each CRB's components in this block (0 before any).
    pub prev_transform: Vec<[i64; QuantTransform::COMPONENTS]>,
    /// Previous residual of each UN's axes in this block (0 before any).
    pub prev_position: Vec<[i64; 3]>,
}

impl BlockModels {
    /// Fresh models for a block of a file with `crbs` CRBs and `uns` UNs.
    pub fn new(crbs: usize, uns: usize) -> BlockModels {
        BlockModels {
            transform: std::array::from_fn(|_| ResidualModel::new()),
            position: std::array::from_fn(|_| ResidualModel::new()),
            prev_transform: vec![[0; QuantTransform::COMPONENTS]; crbs],
            prev_position: vec![[0; 3]; uns],
        }
    }

    /// Heap bytes [`BlockModels::new`] allocates for `crbs` CRBs and `uns` UNs, for the
    /// memory budget.
    pub fn heap_bytes(crbs: u64, uns: u64) -> u64 {
        use std::mem::size_of;
        (QuantTransform::COMPONENTS + POSITION_MODELS) as u64 * ResidualModel::HEAP_BYTES + crbs * size_of::<[i64; QuantTransform::COMPONENTS]>() as u64 + uns * size_of::<[i64; 3]>() as u64
    }
}

/// Adaptive probabilities for one kind of residual (SPEC §3.3.2).
#[derive(Clone, Debug)]
pub struct ResidualModel {
    /// Per context class: zero flag, sign, unary length bits, then mantissa bits per length.
    probs: Vec<u16>,
}

/// Probabilities per context class.
const PER_CLASS: usize = 2 + (MAX_MAGNITUDE_BITS + 1) + MAX_MAGNITUDE_BITS * MAX_MAGNITUDE_BITS;

/// The context class of a residual track whose previous residual was `prev`.
#[inline]
pub fn context_class(prev: i64) -> usize {
    ((64 - prev.unsigned_abs().leading_zeros()) as usize).min(CONTEXT_CLASSES - 1)
}

impl ResidualModel {
    /// Heap bytes [`ResidualModel::new`] allocates, for the memory budget.
    pub const HEAP_BYTES: u64 = (CONTEXT_CLASSES * PER_CLASS * std::mem::size_of::<u16>()) as u64;

    /// Every probability at one half.
    pub fn new() -> ResidualModel {
        ResidualModel { probs: vec![PROB_INIT; CONTEXT_CLASSES * PER_CLASS] }
    }
}

impl Default for ResidualModel {
    fn default() -> ResidualModel {
        ResidualModel::new()
    }
}

/// Index of the probability of mantissa bit `i` of a magnitude of bit length `len`.
#[inline]
fn mantissa_slot(base: usize, len: usize, i: usize) -> usize {
    base + 2 + (MAX_MAGNITUDE_BITS + 1) + (len - 1) * MAX_MAGNITUDE_BITS + i
}

/// Range decoder over a byte slice. Reading past the end is an error, not a panic.
pub struct RangeDecoder<'a> {
    data: &'a [u8],
    pos: usize,
    range: u32,
    code: u32,
    /// Whether a bit needed a byte past the end. Bits then read zero bytes, and the residual
    /// they belong to fails, so the hot path has no error branch of its own.
    overrun: bool,
}

impl<'a> RangeDecoder<'a> {
    /// Starts decoding `data` (SPEC §3.3.1: a zero byte, then four bytes of code).
    pub fn new(data: &'a [u8]) -> Result<RangeDecoder<'a>> {
        if data.len() < 5 {
            return Err(Error::truncated("range-coded stream shorter than its 5-byte start (SPEC §3.3.1)"));
        }
        if data[0] != 0 {
            return Err(Error::malformed("range-coded stream does not start with a zero byte (SPEC §3.3.1)"));
        }
        let code = u32::from_be_bytes([data[1], data[2], data[3], data[4]]);
        Ok(RangeDecoder { data, pos: 5, range: u32::MAX, code, overrun: false })
    }

    #[inline(always)]
    fn bit(&mut self, prob: &mut u16) -> bool {
        let p = u32::from(*prob);
        let bound = (self.range >> PROB_BITS) * p;
        let bit = self.code >= bound;
        // Both outcomes computed and one selected by mask: the bit is as good as random, and a
        // mispredicted branch costs more than the arithmetic of the other side.
        let one = u32::from(bit).wrapping_neg();
        self.range = (bound & !one) | (self.range.wrapping_sub(bound) & one);
        self.code -= bound & one;
        *prob = (((p + (((1 << PROB_BITS) - p) >> MOVE_BITS)) & !one) | ((p - (p >> MOVE_BITS)) & one)) as u16;
        if self.range < TOP {
            let byte = match self.data.get(self.pos) {
                Some(&byte) => byte,
                None => {
                    self.overrun = true;
                    0
                }
            };
            self.pos += 1;
            self.range <<= 8;
            self.code = (self.code << 8) | u32::from(byte);
        }
        bit
    }

    /// Decodes one residual in context class `class` of `model` (SPEC §3.3.2).
    #[inline]
    pub fn residual(&mut self, model: &mut ResidualModel, class: usize) -> Result<i64> {
        let p = &mut model.probs[class * PER_CLASS..(class + 1) * PER_CLASS];
        let (flags, rest) = p.split_at_mut(2);
        let (unary, mantissas) = rest.split_at_mut(MAX_MAGNITUDE_BITS + 1);
        let value = if !self.bit(&mut flags[0]) {
            0
        } else {
            let negative = self.bit(&mut flags[1]);
            let mut len = 1;
            while self.bit(&mut unary[len - 1]) {
                len += 1;
                if len > MAX_MAGNITUDE_BITS {
                    return Err(if self.overrun { ran_out() } else { Error::malformed("residual longer than 40 bits (SPEC §3.3.2)") });
                }
            }
            let mut magnitude: i64 = 1;
            for prob in &mut mantissas[(len - 1) * MAX_MAGNITUDE_BITS..][..len - 1] {
                magnitude = (magnitude << 1) | i64::from(self.bit(prob));
            }
            if negative {
                -magnitude
            } else {
                magnitude
            }
        };
        if self.overrun {
            return Err(ran_out());
        }
        Ok(value)
    }

    /// Bytes consumed so far.
    pub fn position(&self) -> usize {
        self.pos
    }
}

/// The error of a stream that ends before its last residual.
#[cold]
fn ran_out() -> Error {
    Error::truncated("range-coded stream ends early (SPEC §3.3.1)")
}

/// Range encoder (the encoder's half of [`RangeDecoder`]).
pub struct RangeEncoder {
    out: Vec<u8>,
    low: u64,
    range: u32,
    cache: u8,
    cache_size: u64,
}

impl Default for RangeEncoder {
    fn default() -> RangeEncoder {
        RangeEncoder::new()
    }
}

impl RangeEncoder {
    /// An empty stream.
    pub fn new() -> RangeEncoder {
        RangeEncoder { out: Vec::new(), low: 0, range: u32::MAX, cache: 0, cache_size: 1 }
    }

    fn shift_low(&mut self) {
        if self.low < 0xFF00_0000 || self.low > 0xFFFF_FFFF {
            let carry = (self.low >> 32) as u8;
            let mut temp = self.cache;
            loop {
                self.out.push(temp.wrapping_add(carry));
                temp = 0xFF;
                self.cache_size -= 1;
                if self.cache_size == 0 {
                    break;
                }
            }
            self.cache = ((self.low >> 24) & 0xFF) as u8;
        }
        self.cache_size += 1;
        self.low = (self.low & 0x00FF_FFFF) << 8;
    }

    #[inline]
    fn bit(&mut self, prob: &mut u16, bit: bool) {
        let bound = (self.range >> PROB_BITS) * u32::from(*prob);
        if !bit {
            self.range = bound;
            *prob += ((1 << PROB_BITS) - *prob) >> MOVE_BITS;
        } else {
            self.low += u64::from(bound);
            self.range -= bound;
            *prob -= *prob >> MOVE_BITS;
        }
        while self.range < TOP {
            self.range <<= 8;
            self.shift_low();
        }
    }

    /// Encodes one residual (|v| < 2^40) in context class `class` of `model`.
    pub fn residual(&mut self, model: &mut ResidualModel, class: usize, v: i64) {
        let base = class * PER_CLASS;
        let p = &mut model.probs;
        self.bit(&mut p[base], v != 0);
        if v == 0 {
            return;
        }
        self.bit(&mut p[base + 1], v < 0);
        let m = v.unsigned_abs();
        let len = (64 - m.leading_zeros()) as usize;
        assert!(len <= MAX_MAGNITUDE_BITS, "residual {v} is too large to code");
        for i in 1..len {
            self.bit(&mut p[base + 2 + i - 1], true);
        }
        self.bit(&mut p[base + 2 + len - 1], false);
        for i in 0..len - 1 {
            let b = (m >> (len - 2 - i)) & 1 == 1;
            self.bit(&mut p[mantissa_slot(base, len, i)], b);
        }
    }

    /// Flushes and returns the stream.
    pub fn finish(mut self) -> Vec<u8> {
        for _ in 0..5 {
            self.shift_low();
        }
        self.out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn residuals_round_trip_in_every_context() {
        let values: Vec<i64> = (0..5000).map(|i| ((i * 7919) % 2001) as i64 - 1000).chain([0, 1, -1, (1 << 39) + 5, -(1 << 39) - 7, 1 << 20]).collect();
        let mut enc = RangeEncoder::new();
        let mut model = ResidualModel::new();
        let mut prev = 0;
        for &v in &values {
            enc.residual(&mut model, context_class(prev), v);
            prev = v;
        }
        let bytes = enc.finish();
        let mut dec = RangeDecoder::new(&bytes).unwrap();
        let mut model = ResidualModel::new();
        let mut prev = 0;
        for &v in &values {
            let got = dec.residual(&mut model, context_class(prev)).unwrap();
            assert_eq!(got, v);
            prev = got;
        }
    }

    #[test]
    fn truncated_stream_is_an_error() {
        let mut enc = RangeEncoder::new();
        let mut model = ResidualModel::new();
        for i in 0..1000 {
            enc.residual(&mut model, 0, i * 31 - 500);
        }
        let bytes = enc.finish();
        let mut dec = RangeDecoder::new(&bytes[..bytes.len() / 2]).unwrap();
        let mut model = ResidualModel::new();
        let r: Result<Vec<i64>> = (0..1000).map(|_| dec.residual(&mut model, 0)).collect();
        assert!(r.is_err());
    }

    #[test]
    fn skewed_data_compresses_below_a_byte_per_value() {
        let mut enc = RangeEncoder::new();
        let mut model = ResidualModel::new();
        for i in 0..10000 {
            enc.residual(&mut model, 0, if i % 10 == 0 { 1 } else { 0 });
        }
        assert!(enc.finish().len() < 10000 / 8);
    }
}
