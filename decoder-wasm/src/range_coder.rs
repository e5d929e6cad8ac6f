//! Adaptive binary range coding of integer residuals (SPEC §3.3).
//!
//! The coder is LZMA's (Igor Pavlov's LZMA SDK, `lzma-specification.txt`): 32-bit range,
//! 11-bit probabilities adapted by 1/32 of the error after each bit. A residual is binarised
//! as zero flag, sign, bit length in unary, then the bits below the leading one, each with its
//! own adaptive probability; every probability lives in a context chosen by the caller from
//! what both sides already know (the size of the same track's previous residual and the motion
//! of its prediction, and for the sign their signs), so calm and busy trajectories get
//! separate statistics. Deflate's static Huffman codes cannot adapt that way; on particle data
//! this saves about a quarter of the bytes.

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
/// Context classes of a residual (SPEC §3.3.2): 4 of the previous residual on the same track,
/// times 5 of the motion its prediction makes.
pub const CONTEXT_CLASSES: usize = 20;

/// The transform models of one frame block (SPEC §11.2): one per transform component, with
/// the previous residual of every CRB's components for their contexts.
#[derive(Clone, Debug)]
pub struct TransformModels {
    /// Transform components, in [`QuantTransform::components`] order.
    pub transform: [ResidualModel; QuantTransform::COMPONENTS],
    /// Previous residual of each CRB's components in this block (0 before any).
    pub prev: Vec<[Previous; QuantTransform::COMPONENTS]>,
}

impl TransformModels {
    /// Fresh models for a block of a file with `crbs` CRBs.
    pub fn new(crbs: usize) -> TransformModels {
        TransformModels { transform: std::array::from_fn(|_| ResidualModel::new()), prev: vec![[Previous::NONE; QuantTransform::COMPONENTS]; crbs] }
    }

    /// Heap bytes [`TransformModels::new`] allocates for `crbs` CRBs, for the memory budget.
    pub fn heap_bytes(crbs: u64) -> u64 {
        QuantTransform::COMPONENTS as u64 * ResidualModel::HEAP_BYTES + crbs * std::mem::size_of::<[Previous; QuantTransform::COMPONENTS]>() as u64
    }
}

/// The models of one UN group's stream in a frame block (SPEC §11.3): a model per predictor
/// and axis, and the previous residual of every UN of the group for their contexts.
#[derive(Clone, Debug)]
pub struct UnModels {
    /// UN position axes, indexed by [`crate::format::Predictor::position_model`]: residuals of
    /// different predictors have different spreads.
    pub position: [ResidualModel; POSITION_MODELS],
    /// Previous residual of each UN's axes in this block (0 before any), by index in the group.
    pub prev: Vec<[Previous; 3]>,
}

impl UnModels {
    /// Fresh models for a group of `uns` UNs.
    pub fn new(uns: usize) -> UnModels {
        UnModels { position: std::array::from_fn(|_| ResidualModel::new()), prev: vec![[Previous::NONE; 3]; uns] }
    }

    /// Heap bytes [`UnModels::new`] allocates for `uns` UNs, for the memory budget.
    pub fn heap_bytes(uns: u64) -> u64 {
        POSITION_MODELS as u64 * ResidualModel::HEAP_BYTES + uns * std::mem::size_of::<[Previous; 3]>() as u64
    }
}

/// The range adaptive probabilities stay in (SPEC §3.3.1): 31 ..= 2017. A computed
/// probability is held to it too, so that one renormalisation after a bit still leaves the
/// range at least 2^24, as the decoder assumes.
const PROB_MIN: u32 = 31;
const PROB_MAX: u32 = (1 << PROB_BITS) - 31;

/// SPEC §3.3.3: below this probability that all three are zero (a quarter), a UN's zero flags
/// are three decisions, as alone: the joint one would be one more decision about as often as not.
pub const JOINT_MIN: u32 = 1 << (PROB_BITS - 2);

/// SPEC §3.3.3: the probability (of a zero bit, in units of 2^-11) that two events of
/// probabilities `p` and `q` both happen, as if independent; at least [`PROB_MIN`].
#[inline(always)]
fn both(p: u32, q: u32) -> u32 {
    ((p * q) >> PROB_BITS).max(PROB_MIN)
}

/// SPEC §3.3.3: the probability of an event of probability `p`, given that the event `all`
/// (of probability `all`, which implies it) did not happen: `(p − all) / (1 − all)`, within
/// [`PROB_MIN`] ..= [`PROB_MAX`].
#[inline(always)]
fn unless(p: u32, all: u32) -> u32 {
    ((p.saturating_sub(all) << PROB_BITS) / ((1 << PROB_BITS) - all.min(PROB_MAX))).clamp(PROB_MIN, PROB_MAX)
}

/// An adaptive probability moved toward the bit it just coded (SPEC §3.3.1).
#[inline(always)]
fn adapt(prob: &mut u16, bit: bool) {
    let p = *prob;
    *prob = if bit { p - (p >> MOVE_BITS) } else { p + (((1 << PROB_BITS) - p) >> MOVE_BITS) };
}

/// The three zero flags of a UN's residuals at one frame, borrowed from its axes' models in
/// their context classes (SPEC §3.3.3).
struct ZeroFlags<'m> {
    x: &'m mut u16,
    y: &'m mut u16,
    z: &'m mut u16,
}

impl<'m> ZeroFlags<'m> {
    fn of(models: &'m mut [ResidualModel], at: &[ResidualContext; 3]) -> ZeroFlags<'m> {
        let [x, y, z] = models else { unreachable!("three axes") };
        ZeroFlags { x: x.zero(at[0].class), y: y.zero(at[1].class), z: z.zero(at[2].class) }
    }

    /// The probability that all three residuals are zero.
    fn all(&self) -> u32 {
        both(both(u32::from(*self.x), u32::from(*self.y)), u32::from(*self.z))
    }
}

/// Adaptive probabilities for one kind of residual (SPEC §3.3.2).
#[derive(Clone, Debug)]
pub struct ResidualModel {
    /// The zero flag of every context class (the one decision of every residual, so kept
    /// together); per class its signs, unary length bits and the mantissa bits of the short
    /// lengths; then the mantissa bits of the long lengths, shared.
    probs: Vec<u16>,
}

/// Sign probabilities per context class: by the signs of the previous residual and of the
/// motion.
const SIGN_CONTEXTS: usize = 9;
/// Bit lengths whose mantissa bits have probabilities in each class; longer ones share theirs.
const SHORT_LENGTHS: usize = 8;
/// Offsets in a class: sign, unary length, mantissa.
const SIGN_AT: usize = 0;
const UNARY_AT: usize = SIGN_AT + SIGN_CONTEXTS;
const MANTISSA_AT: usize = UNARY_AT + MAX_MAGNITUDE_BITS + 1;
/// Probabilities per context class after its zero flag: 1 + 2 + … + 7 mantissa bits for
/// lengths 2 ..= 8.
const PER_CLASS: usize = MANTISSA_AT + SHORT_LENGTHS * (SHORT_LENGTHS - 1) / 2;
/// Where the classes start, after the zero flags.
const CLASSES_AT: usize = CONTEXT_CLASSES;
/// Where the shared mantissas start.
const LONG_AT: usize = CLASSES_AT + CONTEXT_CLASSES * PER_CLASS;
/// The shared mantissa probabilities of lengths 9 ..= 40.
const LONG_MANTISSAS: usize = (MAX_MAGNITUDE_BITS - SHORT_LENGTHS) * MAX_MAGNITUDE_BITS;

/// Bit length of `|v|`, at most `cap`.
#[inline(always)]
fn capped_bit_length(v: i64, cap: usize) -> usize {
    ((64 - v.unsigned_abs().leading_zeros()) as usize).min(cap)
}

/// What a track's previous residual gives the context of the next (SPEC §3.3.2): its capped
/// bit length and its sign, all a track keeps between residuals.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Previous(u8);

impl Previous {
    /// Before the first residual of a track in a block: as after a zero (sign 0 is 1 << 2).
    pub const NONE: Previous = Previous(1 << 2);

    /// After residual `r`.
    #[inline(always)]
    pub fn of(r: i64) -> Previous {
        Previous(capped_bit_length(r, 3) as u8 | ((r.signum() + 1) as u8) << 2)
    }
}

/// Where a residual is coded (SPEC §3.3.2): its context class and sign context.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ResidualContext {
    class: usize,
    sign: usize,
}

impl ResidualContext {
    /// The context of a residual of a track whose previous residual was `prev`, where the
    /// prediction moves the value by `motion` from the frame before (0 where it is not a
    /// trajectory): how busy the track was, and how fast it goes, set the class (fewer classes
    /// of `prev` than bit lengths: with the motion's, 12 of them learnt too slowly, +0.3–1.3 %
    /// on fem_bunny and rigid_pile); the two signs set the sign's context.
    #[inline(always)]
    pub fn new(prev: Previous, motion: i64) -> ResidualContext {
        let Previous(p) = prev;
        ResidualContext { class: usize::from(p & 3) + 4 * capped_bit_length(motion, 4), sign: 3 * usize::from(p >> 2) + (motion.signum() + 1) as usize }
    }
}

impl ResidualModel {
    /// Heap bytes [`ResidualModel::new`] allocates, for the memory budget.
    pub const HEAP_BYTES: u64 = ((LONG_AT + LONG_MANTISSAS) * std::mem::size_of::<u16>()) as u64;

    /// Every probability at one half.
    pub fn new() -> ResidualModel {
        ResidualModel { probs: vec![PROB_INIT; LONG_AT + LONG_MANTISSAS] }
    }

    /// The zero flag of class `class`.
    #[inline(always)]
    fn zero(&mut self, class: usize) -> &mut u16 {
        &mut self.probs[class]
    }

    /// The signs and unary length bits of class `class`.
    #[inline(always)]
    fn head(&mut self, class: usize) -> &mut [u16] {
        &mut self.probs[CLASSES_AT + class * PER_CLASS..][..MANTISSA_AT]
    }

    /// The probabilities of the mantissa bits (below the leading one) of a magnitude of bit
    /// length `len` in class `class`.
    #[inline(always)]
    fn mantissas(&mut self, class: usize, len: usize) -> &mut [u16] {
        let at = if len <= SHORT_LENGTHS {
            CLASSES_AT + class * PER_CLASS + MANTISSA_AT + (len - 1) * (len.max(2) - 2) / 2
        } else {
            LONG_AT + (len - SHORT_LENGTHS - 1) * MAX_MAGNITUDE_BITS
        };
        &mut self.probs[at..at + len - 1]
    }
}

impl Default for ResidualModel {
    fn default() -> ResidualModel {
        ResidualModel::new()
    }
}

/// Range decoder over a byte slice. Reading past the end is an error, not a panic.
pub struct RangeDecoder<'a> {
    data: &'a [u8],
    pos: usize,
    range: u32,
    code: u32,
    /// Whether a bit needed a byte past the end. Bits then read zero bytes, and
    /// [`RangeDecoder::check`] fails, so the hot path has no error branch of its own.
    overrun: bool,
    /// Whether a residual's unary length ran past [`MAX_MAGNITUDE_BITS`] before any overrun.
    too_long: bool,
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
        Ok(RangeDecoder { data, pos: 5, range: u32::MAX, code, overrun: false, too_long: false })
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

    /// Decodes one residual in context `at` of `model` (SPEC §3.3.2).
    #[inline]
    pub fn residual(&mut self, model: &mut ResidualModel, at: ResidualContext) -> Result<i64> {
        let value = self.residual_unchecked(model, at);
        self.check()?;
        Ok(value)
    }

    /// [`RangeDecoder::residual`] without its check: a stream that ends early or holds a
    /// residual longer than 40 bits gives some value and marks the decoder, and the caller
    /// calls [`RangeDecoder::check`] once for a run of residuals. The zero flag, most
    /// residuals' only decision, is decoded inline.
    #[inline(always)]
    pub fn residual_unchecked(&mut self, model: &mut ResidualModel, at: ResidualContext) -> i64 {
        if self.bit(model.zero(at.class)) {
            self.nonzero(model, at)
        } else {
            0
        }
    }

    /// A bit with the fixed probability `p` (31 ..= 2017) of a zero, which nothing adapts.
    #[inline(always)]
    fn fixed_bit(&mut self, p: u32) -> bool {
        let mut prob = p as u16;
        self.bit(&mut prob)
    }

    /// The three residuals of a UN at one frame (SPEC §3.3.3), unchecked as
    /// [`RangeDecoder::residual_unchecked`]. The three zero flags are decoded as one decision
    /// when all three are zero, the common case, with the probability their models give that
    /// outcome, then as far as needed given that they are not; each flag's model adapts to its
    /// own bit as if it had been coded alone. `model` is the predictor's first position model,
    /// `k` the UN's index in its group.
    #[inline(always)]
    pub fn un_residuals_unchecked(&mut self, models: &mut UnModels, model: usize, k: usize, motion: [i64; 3]) -> [i64; 3] {
        let prev = &mut models.prev[k];
        let at: [ResidualContext; 3] = std::array::from_fn(|a| ResidualContext::new(prev[a], motion[a]));
        let axes = &mut models.position[model..model + 3];
        let zero = ZeroFlags::of(axes, &at);
        let all = zero.all();
        if all < JOINT_MIN {
            // A busy UN: the three flags as three decisions.
            let set = [self.bit(zero.x), self.bit(zero.y), self.bit(zero.z)];
            return self.tails(axes, &at, prev, set);
        }
        if !self.fixed_bit(all) {
            adapt(zero.x, false);
            adapt(zero.y, false);
            adapt(zero.z, false);
            *prev = [Previous::NONE; 3];
            return [0; 3];
        }
        let (px, py, pz) = (u32::from(*zero.x), u32::from(*zero.y), u32::from(*zero.z));
        let x_set = self.fixed_bit(unless(px, all));
        adapt(zero.x, x_set);
        let y_set = if x_set {
            self.bit(zero.y)
        } else {
            let y_set = self.fixed_bit(unless(py, both(py, pz)));
            adapt(zero.y, y_set);
            y_set
        };
        // Not all zero: with x and y zero, z is not.
        let z_set = if x_set || y_set { self.bit(zero.z) } else { true };
        if !(x_set || y_set) {
            adapt(zero.z, true);
        }
        self.tails(axes, &at, prev, [x_set, y_set, z_set])
    }

    /// The rest of each residual whose flag in `set` is 1 (SPEC §3.3.3 step 4); updates `prev`.
    #[inline(always)]
    fn tails(&mut self, axes: &mut [ResidualModel], at: &[ResidualContext; 3], prev: &mut [Previous; 3], set: [bool; 3]) -> [i64; 3] {
        let [mx, my, mz] = axes else { unreachable!("three axes") };
        let x = if set[0] { self.nonzero(mx, at[0]) } else { 0 };
        let y = if set[1] { self.nonzero(my, at[1]) } else { 0 };
        let z = if set[2] { self.nonzero(mz, at[2]) } else { 0 };
        *prev = [Previous::of(x), Previous::of(y), Previous::of(z)];
        [x, y, z]
    }

    /// The rest of a residual whose zero flag said it is not zero.
    #[inline(never)]
    fn nonzero(&mut self, model: &mut ResidualModel, at: ResidualContext) -> i64 {
        let head = model.head(at.class);
        let negative = self.bit(&mut head[SIGN_AT + at.sign]);
        let unary = &mut head[UNARY_AT..];
        let mut len = 1;
        while self.bit(&mut unary[len - 1]) {
            len += 1;
            if len > MAX_MAGNITUDE_BITS {
                // The first failure names the error: an overrun before this one stands.
                self.too_long |= !self.overrun;
                return 0;
            }
        }
        let mut magnitude: i64 = 1;
        for prob in model.mantissas(at.class, len) {
            magnitude = (magnitude << 1) | i64::from(self.bit(prob));
        }
        if negative {
            -magnitude
        } else {
            magnitude
        }
    }

    /// Fails if a residual decoded so far was longer than 40 bits or needed bytes past the end
    /// of the stream, naming whichever came first.
    #[inline(always)]
    pub fn check(&self) -> Result<()> {
        if self.too_long | self.overrun {
            return Err(self.failure());
        }
        Ok(())
    }

    /// The error [`RangeDecoder::check`] returns.
    #[cold]
    fn failure(&self) -> Error {
        if self.too_long {
            Error::malformed("residual longer than 40 bits (SPEC §3.3.2)")
        } else {
            Error::truncated("range-coded stream ends early (SPEC §3.3.1)")
        }
    }

    /// Bytes consumed so far.
    pub fn position(&self) -> usize {
        self.pos
    }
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

    /// Encodes one residual (|v| < 2^40) in context `at` of `model`.
    pub fn residual(&mut self, model: &mut ResidualModel, at: ResidualContext, v: i64) {
        self.bit(model.zero(at.class), v != 0);
        if v != 0 {
            self.nonzero(model, at, v);
        }
    }

    /// The three residuals of a UN at one frame (SPEC §3.3.3), the encoder's half of
    /// [`RangeDecoder::un_residuals_unchecked`].
    pub fn un_residuals(&mut self, models: &mut UnModels, model: usize, k: usize, motion: [i64; 3], v: [i64; 3]) {
        let prev = &mut models.prev[k];
        let at: [ResidualContext; 3] = std::array::from_fn(|a| ResidualContext::new(prev[a], motion[a]));
        *prev = v.map(Previous::of);
        let axes = &mut models.position[model..model + 3];
        let zero = ZeroFlags::of(axes, &at);
        let all = zero.all();
        let set = v.map(|r| r != 0);
        let (px, py, pz) = (u32::from(*zero.x), u32::from(*zero.y), u32::from(*zero.z));
        adapt(zero.x, set[0]);
        adapt(zero.y, set[1]);
        adapt(zero.z, set[2]);
        if all < JOINT_MIN {
            for (p, bit) in [px, py, pz].into_iter().zip(set) {
                self.fixed_bit(p, bit);
            }
        } else {
            self.joint_flags(all, [px, py, pz], set);
        }
        for ((model, at), r) in axes.iter_mut().zip(at).zip(v) {
            if r != 0 {
                self.nonzero(model, at, r);
            }
        }
    }

    /// SPEC §3.3.3 step 2: the joint flag, then the flags as far as needed.
    fn joint_flags(&mut self, all: u32, [px, py, pz]: [u32; 3], set: [bool; 3]) {
        self.fixed_bit(all, set != [false; 3]);
        if set == [false; 3] {
            return;
        }
        self.fixed_bit(unless(px, all), set[0]);
        if set[0] {
            self.fixed_bit(py, set[1]);
            self.fixed_bit(pz, set[2]);
        } else {
            self.fixed_bit(unless(py, both(py, pz)), set[1]);
            if set[1] {
                self.fixed_bit(pz, set[2]);
            }
        }
    }

    /// A bit with the fixed probability `p` (31 ..= 2017) of a zero, which nothing adapts.
    fn fixed_bit(&mut self, p: u32, bit: bool) {
        self.bit(&mut (p as u16), bit);
    }

    /// A residual after its zero flag: sign, unary length, mantissa.
    fn nonzero(&mut self, model: &mut ResidualModel, at: ResidualContext, v: i64) {
        let head = model.head(at.class);
        self.bit(&mut head[SIGN_AT + at.sign], v < 0);
        let m = v.unsigned_abs();
        let len = (64 - m.leading_zeros()) as usize;
        assert!(len <= MAX_MAGNITUDE_BITS, "residual {v} is too large to code");
        for i in 1..len {
            self.bit(&mut head[UNARY_AT + i - 1], true);
        }
        self.bit(&mut head[UNARY_AT + len - 1], false);
        for (i, prob) in model.mantissas(at.class, len).iter_mut().enumerate() {
            self.bit(prob, (m >> (len - 2 - i)) & 1 == 1);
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
    fn no_previous_residual_is_a_zero() {
        assert_eq!(Previous::NONE, Previous::of(0));
    }

    #[test]
    fn residuals_round_trip_in_every_context() {
        let values: Vec<i64> = (0..5000)
            .map(|i| match i % 11 {
                0 => 0,
                1..=3 => (i / 77 % 7) as i64 - 3,
                _ => ((i * 7919) % 2001) as i64 - 1000,
            }).chain([0, 1, -1, (1 << 39) + 5, -(1 << 39) - 7, 1 << 20]).collect();
        // Motions of every class and sign, so that every class and sign context is used.
        let motion = |i: usize| [0i64, 1, -2, 5, -9, 100, -3000][i % 7];
        let mut used = std::collections::HashSet::new();
        let mut enc = RangeEncoder::new();
        let mut model = ResidualModel::new();
        let mut prev = 0;
        for (i, &v) in values.iter().enumerate() {
            let at = ResidualContext::new(Previous::of(prev), motion(i));
            used.insert(at);
            enc.residual(&mut model, at, v);
            prev = v;
        }
        assert_eq!(used.iter().map(|c| c.class).collect::<std::collections::HashSet<_>>().len(), CONTEXT_CLASSES);
        assert_eq!(used.iter().map(|c| c.sign).collect::<std::collections::HashSet<_>>().len(), SIGN_CONTEXTS);
        let bytes = enc.finish();
        let mut dec = RangeDecoder::new(&bytes).unwrap();
        let mut model = ResidualModel::new();
        let mut prev = 0;
        for (i, &v) in values.iter().enumerate() {
            let got = dec.residual(&mut model, ResidualContext::new(Previous::of(prev), motion(i))).unwrap();
            assert_eq!(got, v);
            prev = got;
        }
    }

    #[test]
    fn un_residuals_round_trip() {
        // Triples with every zero pattern, over UNs of every predictor, with motions: long runs
        // of zeros (probabilities at their extremes), and of large values.
        let triple = |i: i64| {
            let v = |k: i64| if (i >> k) & 1 == 1 { ((i * 7 + k * 13) % 21 - 10) << (i % 17) } else { 0 };
            let t = [v(0), v(1), v(2)];
            match (i / 400) % 3 {
                0 => [0; 3],
                // Every axis nonzero for long: each zero flag's probability at its floor.
                1 => [i % 9 + 1, -(i % 7) - 1, i % 5 + 1],
                _ if i % 5 == 0 => [0; 3],
                _ => t,
            }
        };
        let motion = |i: i64| [i % 3 - 1, (i * 5) % 7 - 3, 0];
        let mut enc = RangeEncoder::new();
        let mut models = UnModels::new(4);
        for i in 0..6000 {
            let k = (i % 4) as usize;
            enc.un_residuals(&mut models, 3 * (k % 3), k, motion(i), triple(i));
        }
        let bytes = enc.finish();
        let mut dec = RangeDecoder::new(&bytes).unwrap();
        let mut models = UnModels::new(4);
        for i in 0..6000 {
            let k = (i % 4) as usize;
            assert_eq!(dec.un_residuals_unchecked(&mut models, 3 * (k % 3), k, motion(i)), triple(i), "triple {i}");
        }
        dec.check().unwrap();
    }

    #[test]
    fn truncated_stream_is_an_error() {
        let mut enc = RangeEncoder::new();
        let mut model = ResidualModel::new();
        for i in 0..1000 {
            enc.residual(&mut model, ResidualContext::new(Previous::NONE, 0), i * 31 - 500);
        }
        let bytes = enc.finish();
        let mut dec = RangeDecoder::new(&bytes[..bytes.len() / 2]).unwrap();
        let mut model = ResidualModel::new();
        let r: Result<Vec<i64>> = (0..1000).map(|_| dec.residual(&mut model, ResidualContext::new(Previous::NONE, 0))).collect();
        assert!(r.is_err());
    }

    #[test]
    fn residual_past_40_bits_is_malformed_when_checked() {
        // A code of all ones decodes every bit as 1: the zero flag, the sign and an unending
        // unary length.
        let bytes = [0, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF];
        let mut dec = RangeDecoder::new(&bytes).unwrap();
        let err = dec.residual(&mut ResidualModel::new(), ResidualContext::new(Previous::NONE, 0)).unwrap_err();
        assert_eq!(err.kind(), &crate::error::ErrorKind::Malformed("residual longer than 40 bits (SPEC §3.3.2)".into()));
        // Unchecked, the failure waits for `check`, and an overrun after it does not rename it.
        let mut dec = RangeDecoder::new(&bytes).unwrap();
        let mut model = ResidualModel::new();
        for _ in 0..50 {
            dec.residual_unchecked(&mut model, ResidualContext::new(Previous::NONE, 0));
        }
        assert!(dec.overrun);
        assert_eq!(dec.check().unwrap_err().kind(), err.kind());
    }

    #[test]
    fn skewed_data_compresses_below_a_byte_per_value() {
        let mut enc = RangeEncoder::new();
        let mut model = ResidualModel::new();
        for i in 0..10000 {
            enc.residual(&mut model, ResidualContext::new(Previous::NONE, 0), if i % 10 == 0 { 1 } else { 0 });
        }
        assert!(enc.finish().len() < 10000 / 8);
    }
}
