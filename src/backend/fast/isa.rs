//! Which instructions the fast backend's loops compile to. Its kernels are plain Rust, generic
//! over an [`Isa`] and inlined into one entry point per instruction set: on x86-64 the baseline
//! and AVX2 + FMA (chosen at run time where the CPU has them, every x86-64 CPU of the last
//! decade), elsewhere the target's own (NEON with FMA on aarch64).

/// An instruction set the kernels are compiled for.
pub trait Isa {
    /// `a * b + c`: one fused instruction where the set has it, else a product and a sum (where
    /// `f32::mul_add` would be a library call).
    fn mul_add(a: f32, b: f32, c: f32) -> f32;
}

/// The target's baseline.
pub struct Baseline;

impl Isa for Baseline {
    #[inline(always)]
    fn mul_add(a: f32, b: f32, c: f32) -> f32 {
        #[cfg(target_arch = "aarch64")]
        {
            a.mul_add(b, c)
        }
        #[cfg(not(target_arch = "aarch64"))]
        {
            a * b + c
        }
    }
}

/// x86-64 with AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
pub struct Avx2;

#[cfg(target_arch = "x86_64")]
impl Isa for Avx2 {
    #[inline(always)]
    fn mul_add(a: f32, b: f32, c: f32) -> f32 {
        a.mul_add(b, c)
    }
}

/// Work compiled for each instruction set: `run` and everything it calls must be
/// `#[inline(always)]` so that they take the entry point's instructions.
pub trait Task {
    /// What the work returns.
    type Out;
    /// Do the work with the instructions of `I`.
    fn run<I: Isa>(self) -> Self::Out;
}

/// Run `task` with the best instruction set this CPU has.
pub fn run<T: Task>(task: T) -> T::Out {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
            // SAFETY: the CPU has AVX2 and FMA, checked just above.
            return unsafe { run_avx2(task) };
        }
    }
    task.run::<Baseline>()
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn run_avx2<T: Task>(task: T) -> T::Out {
    task.run::<Avx2>()
}
