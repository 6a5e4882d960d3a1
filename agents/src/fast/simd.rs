//! The run kernel: targets of a run of consecutive cells from per-slot input rows.
//!
//! Storage interleaves `x, y`, so a run of `len` cells is `2 * len` consecutive `f64`s and every
//! lane does the same thing: `s1 = 0 + q0 + q1 + ...` over the first-neighbour slots in order,
//! `s2` likewise over the second-neighbour slots, then [`crate::Coefficients::combine`]'s formula.
//! Vectorising across cells never reorders a lane's sums, and there are no fused multiply-adds,
//! so every variant gives the reference path's bits.
//!
//! Variants: AVX-512 through `std::arch` (masked tails, four vectors in flight), chosen at run
//! time when the CPU has it, and a portable version the compiler vectorises for whatever the
//! build targets (also compiled with AVX2 enabled, used when the CPU has AVX2 but not AVX-512).

/// Computes `n` outputs at `out` from input rows `ins` (`F` first-neighbour slots, then `S`
/// second-neighbour ones) with coefficients `c = [c1, c2]`.
///
/// Outputs are stored 8 values behind the computation (a block is stored only after the next
/// block's inputs are read, the last blocks after every input is read), so `out` may be an
/// input row itself, read up to 4 values (2 cells) either side of each output: every such read
/// sees the old value, as the law requires of cells in the same ring.
///
/// # Safety
/// `ins.len() == F + S`; every `ins[k]` is valid for reading `n` `f64`s and `out` for writing
/// `n`; an input range overlaps `out`'s only as said above.
pub(crate) type RunFn = unsafe fn(out: *mut f64, ins: &[*const f64], n: usize, c: [f64; 2]);

/// The instruction set a fast sweep runs its kernel with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Isa {
    /// `std::arch` AVX-512F kernel.
    Avx512,
    /// The portable kernel compiled with AVX2 enabled.
    Avx2,
    /// The portable kernel as the build targets it.
    Portable,
}

impl Isa {
    /// The best variant this CPU runs.
    pub fn detect() -> Isa {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                return Isa::Avx512;
            }
            if std::arch::is_x86_feature_detected!("avx2") {
                return Isa::Avx2;
            }
        }
        Isa::Portable
    }

    /// Whether this CPU can run the variant.
    pub fn available(self) -> bool {
        match self {
            Isa::Portable => true,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => std::arch::is_x86_feature_detected!("avx512f"),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => std::arch::is_x86_feature_detected!("avx2"),
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }
}

/// The kernel for `isa` (which must be available) with `F` and `S` slots.
pub(crate) fn select<const F: usize, const S: usize>(isa: Isa) -> RunFn {
    assert!(isa.available(), "{isa:?} is not available on this CPU");
    match isa {
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512 => avx512::<F, S>,
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 => avx2::<F, S>,
        _ => portable::<F, S>,
    }
}

#[inline(always)]
fn combine<const F: usize, const S: usize>(s1: f64, s2: f64, c: [f64; 2]) -> f64 {
    if S == 0 {
        s1 * c[0]
    } else if F == 0 {
        s2 * c[1]
    } else {
        s1 * c[0] + s2 * c[1]
    }
}

/// Lanes per chunk of the portable kernel: wide enough for the compiler to use full vectors.
const LANES: usize = 8;

#[inline(always)]
unsafe fn portable_body<const F: usize, const S: usize>(
    out: *mut f64,
    ins: &[*const f64],
    n: usize,
    c: [f64; 2],
) {
    assert_eq!(ins.len(), F + S);
    let chunk = |i: usize, width: usize| {
        let mut s1 = [0.0f64; LANES];
        let mut s2 = [0.0f64; LANES];
        for &p in &ins[..F] {
            // SAFETY: the caller guarantees `n` readable values from every input.
            let row = unsafe { std::slice::from_raw_parts(p.add(i), width) };
            for l in 0..width {
                s1[l] += row[l];
            }
        }
        for &p in &ins[F..] {
            // SAFETY: as above.
            let row = unsafe { std::slice::from_raw_parts(p.add(i), width) };
            for l in 0..width {
                s2[l] += row[l];
            }
        }
        let mut t = [0.0f64; LANES];
        for l in 0..width {
            t[l] = combine::<F, S>(s1[l], s2[l], c);
        }
        t
    };
    let store = |at: usize, t: &[f64; LANES], width: usize| {
        // SAFETY: `out` is writable for `n` values.
        let dst = unsafe { std::slice::from_raw_parts_mut(out.add(at), width) };
        dst.copy_from_slice(&t[..width]);
    };
    let mut pending: Option<(usize, [f64; LANES])> = None;
    let mut i = 0;
    while i + LANES <= n {
        let t = chunk(i, LANES);
        if let Some((at, p)) = pending.replace((i, t)) {
            store(at, &p, LANES);
        }
        i += LANES;
    }
    let tail = (i < n).then(|| chunk(i, n - i));
    if let Some((at, p)) = pending {
        store(at, &p, LANES);
    }
    if let Some(t) = tail {
        store(i, &t, n - i);
    }
}

unsafe fn portable<const F: usize, const S: usize>(
    out: *mut f64,
    ins: &[*const f64],
    n: usize,
    c: [f64; 2],
) {
    // SAFETY: forwarded contract.
    unsafe { portable_body::<F, S>(out, ins, n, c) }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn avx2<const F: usize, const S: usize>(
    out: *mut f64,
    ins: &[*const f64],
    n: usize,
    c: [f64; 2],
) {
    // SAFETY: forwarded contract; `select` checked the CPU has AVX2.
    unsafe { portable_body::<F, S>(out, ins, n, c) }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn avx512<const F: usize, const S: usize>(
    out: *mut f64,
    ins: &[*const f64],
    n: usize,
    c: [f64; 2],
) {
    use std::arch::x86_64::*;
    assert_eq!(ins.len(), F + S);
    let c1 = _mm512_set1_pd(c[0]);
    let c2 = _mm512_set1_pd(c[1]);
    let comb = |s1: __m512d, s2: __m512d| {
        if S == 0 {
            _mm512_mul_pd(s1, c1)
        } else if F == 0 {
            _mm512_mul_pd(s2, c2)
        } else {
            _mm512_add_pd(_mm512_mul_pd(s1, c1), _mm512_mul_pd(s2, c2))
        }
    };
    let block = |p: *const f64, mask: __mmask8| {
        // SAFETY: masked lanes are neither read nor faulted on; the rest is within range.
        unsafe { _mm512_maskz_loadu_pd(mask, p) }
    };
    let mut i = 0;
    let mut pending: Option<(usize, [__m512d; 4])> = None;
    // SAFETY (all loads and stores below): within the caller's `n` values of each row.
    unsafe {
        while i + 32 <= n {
            let mut s1 = [_mm512_setzero_pd(); 4];
            let mut s2 = [_mm512_setzero_pd(); 4];
            for &p in &ins[..F] {
                let p = p.add(i);
                for (v, s) in s1.iter_mut().enumerate() {
                    *s = _mm512_add_pd(*s, _mm512_loadu_pd(p.add(8 * v)));
                }
            }
            for &p in &ins[F..] {
                let p = p.add(i);
                for (v, s) in s2.iter_mut().enumerate() {
                    *s = _mm512_add_pd(*s, _mm512_loadu_pd(p.add(8 * v)));
                }
            }
            let t = [0, 1, 2, 3].map(|v| comb(s1[v], s2[v]));
            if let Some((at, p)) = pending.replace((i, t)) {
                for (v, x) in p.iter().enumerate() {
                    _mm512_storeu_pd(out.add(at + 8 * v), *x);
                }
            }
            i += 32;
        }
        // The last (up to 4) vectors, the final one masked: all computed before any store.
        let mut tail = [(0usize, 0 as __mmask8, _mm512_setzero_pd()); 4];
        let mut count = 0;
        while i < n {
            let left = n - i;
            let mask: __mmask8 = if left >= 8 { 0xff } else { (1u8 << left) - 1 };
            let mut s1 = _mm512_setzero_pd();
            let mut s2 = _mm512_setzero_pd();
            for &p in &ins[..F] {
                s1 = _mm512_add_pd(s1, block(p.add(i), mask));
            }
            for &p in &ins[F..] {
                s2 = _mm512_add_pd(s2, block(p.add(i), mask));
            }
            tail[count] = (i, mask, comb(s1, s2));
            count += 1;
            i += 8;
        }
        if let Some((at, p)) = pending {
            for (v, x) in p.iter().enumerate() {
                _mm512_storeu_pd(out.add(at + 8 * v), *x);
            }
        }
        for &(at, mask, x) in &tail[..count] {
            _mm512_mask_storeu_pd(out.add(at), mask, x);
        }
    }
}
