//! One flapping wing: strips, twist, plunge and the body-frame wrench (docs/model.md §4, §4.5).
//!
//! The wing turns about its hinge E with arm angle q_w (q4 right, q7 left, tip up +); the spar
//! is set up by the root dihedral Γ, so its direction in the body frame (FLU) is
//! `s_R = (0, −cos ψ, sin ψ)` / `s_L = (0, cos ψ, sin ψ)` with ψ = q_w + Γ, and the upward
//! normal `n_R = (0, sin ψ, cos ψ)` / `n_L = (0, −sin ψ, cos ψ)`.
//!
//! Strips sit at Gauss–Legendre nodes on [0, R] (2–3 nodes match 48 midpoint strips within
//! 0.5 % lift and 0.2 mN thrust, docs/model.md §9). Each strip's plunge is
//! ḣ = −r q̇_w (positive down), its pitch θ = θ_a + θ_w + δθ with the dynamic twist δθ of
//! [`TwistLaw`]. The local freestream (speed, θ_a and the thrust/lift directions) is supplied per
//! strip by the caller: uniform for the tethered bed, from the body motion and wind in free
//! flight (docs/model.md §4.6).
//!
//! Each strip force `dF = dT t̂ + dL l̂` is applied on the spar at `E + r s_w`; the pitching
//! couples (normal forces behind the leading edge, dM_ac, dM_a) act about the spar. Results are
//! evaluated at q̈1 = 0 together with their derivative with respect to q̈1 (apparent mass), so
//! the caller adds `q̈1 × sensitivity` once it has solved the crank equation.

use nalgebra::{Matrix3, Matrix6, Vector3};

use super::section::{SectionModel, StripConsts, StripGeometry, StripState};
use crate::math::portable::{Lane, F2};
use crate::model::kinematics::WingMotion;
use crate::model::params::{Params, TwistLaw};

/// Largest supported strip count per wing.
pub const MAX_STRIPS: usize = 8;

/// Which wing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    /// Right wing (body −y), angle q4.
    Right,
    /// Left wing (body +y), angle q7.
    Left,
}

/// Gauss–Legendre nodes and weights on [−1, 1] for n = 1..=8 (positive half; symmetric).
fn gauss_legendre(n: usize) -> ([f64; MAX_STRIPS], [f64; MAX_STRIPS]) {
    let half: &[(f64, f64)] = match n {
        1 => &[(0.0, 2.0)],
        2 => &[(0.577_350_269_189_625_8, 1.0)],
        3 => &[(0.0, 0.888_888_888_888_888_9), (0.774_596_669_241_483_4, 0.555_555_555_555_555_6)],
        4 => &[
            (0.339_981_043_584_856_3, 0.652_145_154_862_546_1),
            (0.861_136_311_594_052_6, 0.347_854_845_137_453_9),
        ],
        5 => &[
            (0.0, 0.568_888_888_888_888_9),
            (0.538_469_310_105_683_1, 0.478_628_670_499_366_5),
            (0.906_179_845_938_664_0, 0.236_926_885_056_189_1),
        ],
        6 => &[
            (0.238_619_186_083_196_9, 0.467_913_934_572_691_0),
            (0.661_209_386_466_264_5, 0.360_761_573_048_138_6),
            (0.932_469_514_203_152_0, 0.171_324_492_379_170_3),
        ],
        7 => &[
            (0.0, 0.417_959_183_673_469_4),
            (0.405_845_151_377_397_2, 0.381_830_050_505_118_9),
            (0.741_531_185_599_394_4, 0.279_705_391_489_276_7),
            (0.949_107_912_342_758_5, 0.129_484_966_168_869_7),
        ],
        _ => &[
            (0.183_434_642_495_649_8, 0.362_683_783_378_362_0),
            (0.525_532_409_916_329_0, 0.313_706_645_877_887_3),
            (0.796_666_477_413_626_7, 0.222_381_034_453_374_5),
            (0.960_289_856_497_536_2, 0.101_228_536_290_376_3),
        ],
    };
    let (mut x, mut w) = ([0.0; MAX_STRIPS], [0.0; MAX_STRIPS]);
    let mut i = 0;
    // ascending order: negative nodes first, then zero (odd n), then positive
    for &(xi, wi) in half.iter().rev() {
        if xi > 0.0 {
            x[i] = -xi;
            w[i] = wi;
            i += 1;
        }
    }
    for &(xi, wi) in half {
        x[i] = xi;
        w[i] = wi;
        i += 1;
    }
    debug_assert_eq!(i, n.clamp(1, MAX_STRIPS));
    (x, w)
}

/// The local freestream of one strip on both wings at once, packed in two lanes (lane 0:
/// `frames[0]`, lane 1: `frames[1]`); the fields of [`StripInflow`] plus 1/U.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct PairInflow {
    /// U [m/s].
    pub u: F2,
    /// 1/U [s/m].
    pub inv_u: F2,
    /// θ_a [rad].
    pub theta_a: F2,
    /// cos θ_a.
    pub cos_theta_a: F2,
    /// sin θ_a.
    pub sin_theta_a: F2,
    /// Thrust direction (x, y, z).
    pub thrust_dir: [F2; 3],
    /// Lift direction (x, y, z).
    pub lift_dir: [F2; 3],
    /// Body rotation rate about the section's nose-up axis [rad/s].
    pub pitch_rate: F2,
}

impl PairInflow {
    /// Two strips' inflows with their 1/U, lane 0 then lane 1.
    #[inline(always)]
    pub(crate) fn pack(a: (StripInflow, f64), b: (StripInflow, f64)) -> Self {
        let (a, inv_a, b, inv_b) = (a.0, a.1, b.0, b.1);
        let v =
            |x: &Vector3<f64>, y: &Vector3<f64>| [F2([x.x, y.x]), F2([x.y, y.y]), F2([x.z, y.z])];
        Self {
            u: F2([a.u, b.u]),
            inv_u: F2([inv_a, inv_b]),
            theta_a: F2([a.theta_a, b.theta_a]),
            cos_theta_a: F2([a.cos_theta_a, b.cos_theta_a]),
            sin_theta_a: F2([a.sin_theta_a, b.sin_theta_a]),
            thrust_dir: v(&a.thrust_dir, &b.thrust_dir),
            lift_dir: v(&a.lift_dir, &b.lift_dir),
            pitch_rate: F2([a.pitch_rate, b.pitch_rate]),
        }
    }
}

/// Source of the freestream of strip `i` on both wings (lane 0, lane 1) at once, given the
/// strip's positions, with 1/U.
pub(crate) trait PairFlows {
    /// Freestream and 1/U of strip `i` on each wing.
    fn flows(&mut self, i: usize, pos: [Vector3<f64>; 2]) -> PairInflow;
}

/// A per-strip closure of one wing as [`PairFlows`] (both lanes get its result).
struct OneWing<F>(F);

impl<F: FnMut(usize, &Vector3<f64>) -> StripInflow> PairFlows for OneWing<F> {
    #[inline(always)]
    fn flows(&mut self, i: usize, pos: [Vector3<f64>; 2]) -> PairInflow {
        let f = (self.0)(i, &pos[0]);
        let inv = 1.0 / f.u;
        PairInflow::pack((f, inv), (f, inv))
    }
}

/// State of the crank that drives the wings.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CrankMotion {
    /// cos q1.
    pub cos_q1: f64,
    /// sin q1.
    pub sin_q1: f64,
    /// q̇1 [rad/s].
    pub rate: f64,
}

/// Local freestream at one strip.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StripInflow {
    /// Speed U of the air relative to the (non-flapping) strip point [m/s].
    pub u: f64,
    /// θ_a: pitch of the flapping axis relative to U [rad].
    pub theta_a: f64,
    /// cos θ_a.
    pub cos_theta_a: f64,
    /// sin θ_a.
    pub sin_theta_a: f64,
    /// Unit vector of section thrust (along the direction of motion through the air).
    pub thrust_dir: Vector3<f64>,
    /// Unit vector of section lift (⊥ U, in the section plane).
    pub lift_dir: Vector3<f64>,
    /// Body rotation rate about the section's nose-up axis, added to θ̇ [rad/s].
    pub pitch_rate: f64,
}

/// Body-frame geometry of one wing at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WingFrame {
    /// Hinge E relative to the moment reference point [m].
    pub hinge: Vector3<f64>,
    /// Unit spar direction s_w (outboard).
    pub spar: Vector3<f64>,
    /// Unit upward wing normal n_w.
    pub normal: Vector3<f64>,
    /// Axis of a nose-up section couple (s_R for the right wing, −s_L for the left).
    pub pitch_axis: Vector3<f64>,
    /// cos ψ of the spar angle ψ = q_w + Γ.
    pub cos_spar: f64,
}

/// Integrated loads of one wing, at q̈1 = 0, plus their q̈1-derivatives.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WingLoads {
    /// Force [N] in the frame of the supplied directions.
    pub force: Vector3<f64>,
    /// Moment about the reference point [N m].
    pub moment: Vector3<f64>,
    /// ∂force/∂q̈1.
    pub force_qdd: Vector3<f64>,
    /// ∂moment/∂q̈1.
    pub moment_qdd: Vector3<f64>,
    /// Seed eq. 22 lift Σ cos(ψ) dL [N].
    pub lift: f64,
    /// ∂lift/∂q̈1.
    pub lift_qdd: f64,
    /// Seed eq. 23 thrust Σ dT [N].
    pub thrust: f64,
    /// ∂thrust/∂q̈1.
    pub thrust_qdd: f64,
    /// Hinge moment M_w (raises the tip +) [N m].
    pub hinge: f64,
    /// ∂M_w/∂q̈1 [kg m²/rad].
    pub hinge_qdd: f64,
    /// Mean attached-flow weight over the strips (1 = fully attached).
    pub attached: f64,
    /// The wing's apparent mass against the body's own acceleration (docs/model.md §6.2); zero
    /// where the caller does not sum it (the hinge-only loads, `Vehicle::evaluate`).
    pub added_mass: AddedMass,
}

/// A wing's apparent mass against the body's acceleration, about the moment reference:
/// `Σ m_a [n_c; p × n_c][n_c; p × n_c]ᵀ` over the strips, with `m_a` the strip's apparent mass
/// ([`super::section`]: ρπc²/4 dr, halved where the flow is separated), `n_c` its chord normal
/// and `p` its position on the spar. Blocks: translation–translation [kg], translation–rotation
/// [kg m], rotation–rotation [kg m²].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AddedMass {
    /// Σ m_a n_c n_cᵀ [kg].
    pub tt: Matrix3<f64>,
    /// Σ m_a n_c (p × n_c)ᵀ [kg m].
    pub tr: Matrix3<f64>,
    /// Σ m_a (p × n_c)(p × n_c)ᵀ [kg m²], summed on the lower triangle (the upper mirrors it;
    /// summed there its entries would differ only in rounding).
    pub rr: Matrix3<f64>,
}

impl Default for AddedMass {
    fn default() -> Self {
        Self { tt: Matrix3::zeros(), tr: Matrix3::zeros(), rr: Matrix3::zeros() }
    }
}

impl AddedMass {
    /// Add strip `m_a` with chord normal `n_c` at `p`.
    #[inline(always)]
    fn add_strip(&mut self, m_a: f64, n_c: Vector3<f64>, p: &Vector3<f64>) {
        let q = p.cross(&n_c);
        let mn = n_c * m_a;
        let mq = q * m_a;
        self.tt += mn * n_c.transpose();
        self.tr += mn * q.transpose();
        // rr's lower triangle only: its (i, j) and (j, i) differ only in rounding, the body's
        // Cholesky reads the lower one, and `mirror_rr` copies it up once after the strips
        for i in 0..3 {
            for j in 0..=i {
                self.rr[(i, j)] += mq[i] * q[j];
            }
        }
    }

    /// Fill rr's upper triangle from its lower one (after the last [`Self::add_strip`]).
    #[inline(always)]
    fn mirror_rr(&mut self) {
        for i in 0..3 {
            for j in 0..i {
                self.rr[(j, i)] = self.rr[(i, j)];
            }
        }
    }

    /// The 6×6 symmetric matrix `[[tt, tr], [trᵀ, rr]]` of this and `other` together.
    #[inline(always)]
    pub fn matrix_with(&self, other: &AddedMass) -> Matrix6<f64> {
        Matrix6::from_fn(|r, c| match (r < 3, c < 3) {
            (true, true) => self.tt[(r, c)] + other.tt[(r, c)],
            (true, false) => self.tr[(r, c - 3)] + other.tr[(r, c - 3)],
            (false, true) => self.tr[(c, r - 3)] + other.tr[(c, r - 3)],
            (false, false) => self.rr[(r - 3, c - 3)] + other.rr[(r - 3, c - 3)],
        })
    }

    fn scaled(&self, k: f64) -> AddedMass {
        AddedMass { tt: self.tt * k, tr: self.tr * k, rr: self.rr * k }
    }
}

impl WingLoads {
    /// The loads once the crank acceleration `qdd` [rad/s²] is known.
    #[inline]
    pub fn at(&self, qdd: f64) -> WingLoads {
        WingLoads {
            force: self.force + self.force_qdd * qdd,
            moment: self.moment + self.moment_qdd * qdd,
            lift: self.lift + self.lift_qdd * qdd,
            thrust: self.thrust + self.thrust_qdd * qdd,
            hinge: self.hinge + self.hinge_qdd * qdd,
            ..*self
        }
    }

    /// Every load and sensitivity scaled by `k` (a lifting-area scale: all strip loads are
    /// proportional to the strip width); the attached-flow weight is unchanged.
    #[inline]
    pub fn scaled(&self, k: f64) -> WingLoads {
        WingLoads {
            force: self.force * k,
            moment: self.moment * k,
            force_qdd: self.force_qdd * k,
            moment_qdd: self.moment_qdd * k,
            lift: self.lift * k,
            lift_qdd: self.lift_qdd * k,
            thrust: self.thrust * k,
            thrust_qdd: self.thrust_qdd * k,
            hinge: self.hinge * k,
            hinge_qdd: self.hinge_qdd * k,
            attached: self.attached,
            added_mass: self.added_mass.scaled(k),
        }
    }
}

/// Precomputed wing model.
#[derive(Debug, Clone, PartialEq)]
pub struct WingModel {
    section: SectionModel,
    strips: [StripGeometry; MAX_STRIPS],
    /// Per-strip products for the strip kernel.
    consts: [StripConsts; MAX_STRIPS],
    /// Twist gain per strip: β0 r / G0 (rate law) or β0 r (seed law) [rad].
    twist_gain: [f64; MAX_STRIPS],
    n: usize,
    theta_w: f64,
    twist: TwistLaw,
    y_e: f64,
    /// cos Γ, sin Γ of each wing's root angle (right, left: Γ ± δ_Γ/2, docs/model.md §4.7).
    cos_dih: [f64; 2],
    sin_dih: [f64; 2],
    /// Each wing's lifting-area scale (right, left: 1 ± δ_A/2).
    area_scale: [f64; 2],
}

impl WingModel {
    /// Build from the vehicle parameters.
    pub fn new(p: &Params) -> Self {
        let w = &p.wing;
        let section = SectionModel::new(&p.aero, w.aspect_ratio(), w.alpha0, w.c_mac);
        let n = w.strips.clamp(1, MAX_STRIPS);
        let (x, wt) = gauss_legendre(n);
        let mut strips = [StripGeometry::default(); MAX_STRIPS];
        let mut twist_gain = [0.0; MAX_STRIPS];
        for i in 0..n {
            let r = 0.5 * w.semi_span * (1.0 + x[i]);
            let chord = w.chord(r);
            strips[i] = StripGeometry {
                r,
                chord,
                dr: 0.5 * w.semi_span * wt[i],
                log10_c_over_nu: crate::math::portable::log10(chord) - section.log10_nu(),
                laminar_cdf: 2.656 * (p.aero.nu / chord).sqrt(),
            };
            twist_gain[i] = match w.twist {
                TwistLaw::Rate => w.beta0 * r / w.twist_g0,
                TwistLaw::Seed => w.beta0 * r,
            };
        }
        let mut consts = [StripConsts::default(); MAX_STRIPS];
        for i in 0..n {
            consts[i] = section.strip_consts(&strips[i]);
        }
        let [d_r, d_l] = p.asymmetry.root_offsets();
        let dih = [w.root_dihedral + d_r, w.root_dihedral + d_l];
        Self {
            section,
            strips,
            consts,
            twist_gain,
            n,
            theta_w: w.theta_w,
            twist: w.twist,
            y_e: p.linkage.y_e_mm * 1e-3,
            cos_dih: dih.map(crate::math::portable::cos),
            sin_dih: dih.map(crate::math::portable::sin),
            area_scale: p.asymmetry.area_scales(),
        }
    }

    /// Number of strips per wing.
    pub fn strip_count(&self) -> usize {
        self.n
    }

    /// Strip geometry (first [`Self::strip_count`] entries are valid).
    pub fn strips(&self) -> &[StripGeometry] {
        &self.strips[..self.n]
    }

    /// Body-frame geometry of a wing whose arm moves as `motion`, with the hinge line centre
    /// (mid-point between the hinges) at `hinge_centre` relative to the moment reference.
    #[inline]
    pub fn frame(&self, side: Side, motion: &WingMotion, hinge_centre: Vector3<f64>) -> WingFrame {
        let [cq, sq] = motion.dir;
        let k = side as usize;
        let cpsi = cq * self.cos_dih[k] - sq * self.sin_dih[k];
        let spsi = sq * self.cos_dih[k] + cq * self.sin_dih[k];
        match side {
            Side::Right => {
                let spar = Vector3::new(0.0, -cpsi, spsi);
                WingFrame {
                    hinge: hinge_centre + Vector3::new(0.0, -self.y_e, 0.0),
                    spar,
                    normal: Vector3::new(0.0, spsi, cpsi),
                    pitch_axis: spar,
                    cos_spar: cpsi,
                }
            }
            Side::Left => {
                let spar = Vector3::new(0.0, cpsi, spsi);
                WingFrame {
                    hinge: hinge_centre + Vector3::new(0.0, self.y_e, 0.0),
                    spar,
                    normal: Vector3::new(0.0, -spsi, cpsi),
                    pitch_axis: -spar,
                    cos_spar: cpsi,
                }
            }
        }
    }

    /// Position of strip `i` on the spar, relative to the moment reference [m].
    #[inline]
    pub fn strip_position(&self, frame: &WingFrame, i: usize) -> Vector3<f64> {
        frame.hinge + frame.spar * self.strips[i].r
    }

    /// Loads of one wing. `inflow(i, position)` gives the local freestream of strip `i`.
    #[inline]
    pub fn loads<F>(
        &self,
        frame: &WingFrame,
        motion: &WingMotion,
        crank: &CrankMotion,
        inflow: F,
    ) -> WingLoads
    where
        F: FnMut(usize, &Vector3<f64>) -> StripInflow,
    {
        self.integrate::<f64, true, _>(
            [frame, frame],
            [motion, motion],
            crank,
            &mut OneWing(inflow),
            true,
        )[0]
    }

    /// Only the hinge moment M_w, ∂M_w/∂q̈1 and the attached weight of [`Self::loads`]
    /// (bit-identical to those fields of it); the other fields are zero.
    #[inline]
    pub fn hinge_loads<F>(
        &self,
        frame: &WingFrame,
        motion: &WingMotion,
        crank: &CrankMotion,
        inflow: F,
    ) -> WingLoads
    where
        F: FnMut(usize, &Vector3<f64>) -> StripInflow,
    {
        self.integrate::<f64, false, _>(
            [frame, frame],
            [motion, motion],
            crank,
            &mut OneWing(inflow),
            false,
        )[0]
    }

    /// Both wings at once (lane 0: `frames[0]`, lane 1: `frames[1]`), with packed arithmetic in
    /// the strip kernel; each wing's loads are bit-identical to [`Self::loads`] (`FULL`) or
    /// [`Self::hinge_loads`] of that wing, times the wing's lifting-area scale (lane 0 is the
    /// right wing, lane 1 the left; exactly 1 without `asymmetry.area`). `inflow(i, positions)`
    /// returns strip `i`'s freestream and 1/U on each wing, given the strip's position on each.
    /// `added_mass = false` leaves [`WingLoads::added_mass`] zero (and skips its sums).
    #[inline(always)]
    pub(crate) fn integrate_pair<const FULL: bool, F: PairFlows>(
        &self,
        frames: [&WingFrame; 2],
        motions: [&WingMotion; 2],
        crank: &CrankMotion,
        inflow: &mut F,
        added_mass: bool,
    ) -> [WingLoads; 2] {
        let mut out = self.integrate::<F2, FULL, F>(frames, motions, crank, inflow, added_mass);
        if self.area_scale != [1.0, 1.0] {
            out = [out[0].scaled(self.area_scale[0]), out[1].scaled(self.area_scale[1])];
        }
        out
    }

    /// The strip loop behind [`Self::loads`] (`FULL`), [`Self::hinge_loads`] and
    /// [`Self::integrate_pair`], for `T::N` wings (the first `T::N` of `frames`, `motions`).
    #[inline(always)]
    fn integrate<T: Lane, const FULL: bool, F: PairFlows>(
        &self,
        frames: [&WingFrame; 2],
        motions: [&WingMotion; 2],
        crank: &CrankMotion,
        inflow: &mut F,
        added_mass: bool,
    ) -> [WingLoads; 2] {
        let c = T::splat;
        let lane = |f: &dyn Fn(&WingMotion) -> f64| {
            let v = [f(motions[0]), f(motions[1])];
            T::splat(0.0).map_index(|l| v[l])
        };
        let qd = c(crank.rate);
        let (w1, w2, w3) = (lane(&|m| m.d[0]), lane(&|m| m.d[1]), lane(&|m| m.d[2]));
        let wing_rate = w1 * qd;
        let wing_acc0 = w2 * qd * qd;
        let omega = c(crank.rate.abs());
        // twist rates per unit gain
        let (t0, t1, t2, t3) = match self.twist {
            TwistLaw::Rate => (w1, w2 * qd, w3 * qd * qd, w2),
            TwistLaw::Seed => {
                let (cq, sq) = (c(crank.cos_q1), c(crank.sin_q1));
                (cq, -sq * qd, -cq * qd * qd, -sq)
            }
        };
        let mut out = [WingLoads::default(); 2];
        // Σ dF, Σ r dF (moments: Σ (E + r s) × dF = E × Σ dF + s × Σ r dF), and the couples,
        // per lane (x, y, z components)
        let z = [c(0.0); 3];
        let (mut f, mut fr, mut f_q, mut fr_q) = (z, z, z, z);
        let (mut couple, mut couple_q, mut lift, mut lift_q) = (c(0.0), c(0.0), c(0.0), c(0.0));
        let (mut thrust, mut thrust_q) = (c(0.0), c(0.0));
        let (mut attached, mut hinge, mut hinge_q) = (c(0.0), c(0.0), c(0.0));
        let theta_w = c(self.theta_w);
        // the first `T::N` lanes of a packed pair
        let lanes = |v: F2| T::splat(0.0).map_index(|l| v.0[l]);
        for i in 0..self.n {
            let k = &self.consts[i];
            let r = c(self.strips[i].r);
            let gain = c(self.twist_gain[i]);
            let twist = gain * t0;
            let pos = [self.strip_position(frames[0], i), self.strip_position(frames[1], i)];
            let fl = inflow.flows(i, pos);
            let st = StripState {
                u: lanes(fl.u),
                inv_u: lanes(fl.inv_u),
                cos_a: lanes(fl.cos_theta_a),
                sin_a: lanes(fl.sin_theta_a),
                theta_bar: lanes(fl.theta_a) + theta_w,
                pitch_rel: theta_w + twist,
                twist,
                theta_dot: gain * t1 + lanes(fl.pitch_rate),
                theta_ddot: gain * t2,
                theta_ddot_qdd: gain * t3,
                h_dot: -r * wing_rate,
                h_ddot: -r * wing_acc0,
                h_ddot_qdd: -r * w1,
                omega,
            };
            let s = self.section.strip::<T, FULL>(k, &st);
            attached = attached + s.attached;
            hinge = hinge + r * s.dperp;
            hinge_q = hinge_q + r * s.dperp_qdd;
            if FULL {
                let (dn, dfx, dn_q) = (s.dn, s.dfx, s.dn_qdd);
                let (ct, stt) = (s.cos_theta, s.sin_theta);
                let dl = dn * ct + dfx * stt;
                let dt = dfx * ct - dn * stt;
                // only dN depends on q̈1: d(dL, dT)/dq̈1 = dN_qdd (cos θ, −sin θ)
                let dl_q = dn_q * ct;
                let dt_q = -dn_q * stt;
                for j in 0..3 {
                    let (td, ld) = (lanes(fl.thrust_dir[j]), lanes(fl.lift_dir[j]));
                    let df = td * dt + ld * dl;
                    let df_q = td * dt_q + ld * dl_q;
                    f[j] = f[j] + df;
                    fr[j] = fr[j] + df * r;
                    f_q[j] = f_q[j] + df_q;
                    fr_q[j] = fr_q[j] + df_q * r;
                }
                couple = couple + s.dm_le;
                couple_q = couple_q + s.dm_le_qdd;
                if added_mass {
                    for l in 0..T::N {
                        let (n, cr, sr) = (&frames[l].normal, s.cos_rel.get(l), s.sin_rel.get(l));
                        let n_c = Vector3::new(n.x * cr - sr, n.y * cr, n.z * cr);
                        out[l].added_mass.add_strip(s.apparent_mass.get(l), n_c, &pos[l]);
                    }
                }
                lift = lift + dl;
                lift_q = lift_q + dl_q;
                thrust = thrust + dt;
                thrust_q = thrust_q + dt_q;
            }
        }
        for l in 0..T::N {
            let (o, frame) = (&mut out[l], frames[l]);
            o.hinge = hinge.get(l);
            o.hinge_qdd = hinge_q.get(l);
            if FULL {
                let v = |a: &[T; 3]| Vector3::new(a[0].get(l), a[1].get(l), a[2].get(l));
                let (f, fr, f_q, fr_q) = (v(&f), v(&fr), v(&f_q), v(&fr_q));
                o.force = f;
                o.force_qdd = f_q;
                o.moment = frame.hinge.cross(&f)
                    + frame.spar.cross(&fr)
                    + frame.pitch_axis * couple.get(l);
                o.moment_qdd = frame.hinge.cross(&f_q)
                    + frame.spar.cross(&fr_q)
                    + frame.pitch_axis * couple_q.get(l);
                o.lift = frame.cos_spar * lift.get(l);
                o.lift_qdd = frame.cos_spar * lift_q.get(l);
                o.thrust = thrust.get(l);
                o.thrust_qdd = thrust_q.get(l);
            }
            o.attached = attached.get(l) / self.n as f64;
            if FULL && added_mass {
                o.added_mass.mirror_rr();
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gauss_legendre_integrates_polynomials_exactly() {
        for n in 1..=MAX_STRIPS {
            let (x, w) = gauss_legendre(n);
            for deg in 0..(2 * n) {
                let exact = if deg % 2 == 1 { 0.0 } else { 2.0 / (deg as f64 + 1.0) };
                let q: f64 = (0..n).map(|i| w[i] * (0..deg).fold(1.0, |p, _| p * x[i])).sum();
                assert!((q - exact).abs() < 1e-14, "n={n} deg={deg}: {q} vs {exact}");
            }
            for i in 1..n {
                assert!(x[i] > x[i - 1]);
            }
        }
    }
}
