//! The policy-conditioning vector `η_i` (paper §3.2.2) and the mothership's rule table.
//!
//! `η = [α_safe, α_avoid, v_max, τ_comm, τ_reassign, ρ_recover]`: safety margin (VMAS units),
//! collision-avoidance weight, speed bound (VMAS units/s), seconds without guidance before
//! fallback autonomy, reassignment threshold ε of the pairwise exchange (VMAS units), recovery
//! priority in `[0, 1]`. [`Eta`] is `laei-config`'s `Guidance`, so its defaults are the `[guidance]` defaults.
//!
//! [`recommend`] starts from a base η (the mission's configured one) and applies every rule
//! whose condition holds, in the order below, multiplicatively on the base; then it clamps each
//! entry to [`EtaBounds`]. Rules are independent of each other's output except through the clamp.
//!
//! | rule | condition (on [`UavContext`]) | change |
//! | --- | --- | --- |
//! | R1 poor link | `link_quality < 0.5`; deficit `d = (0.5 − q)/0.5 ∈ (0, 1]` | `α_safe ×(1 + 0.5d)`, `τ_comm ×(1 + d)`, `v_max ×(1 − 0.4d)` |
//! | R2 congestion | `neighbours_within_2_alpha ≥ 2`; `c = min(n − 1, 4)/4 ∈ (0, 1]` | `α_avoid ×(1 + c)`, `α_safe ×(1 + 0.25c)`, `v_max ×(1 − 0.3c)` |
//! | R3 final approach | `progress ≥ 0.9` | `τ_reassign ×2` (no late goal churn), `v_max ×0.8` |
//! | R4 swarm lost UAVs | `failures_in_swarm ≥ 1` | `ρ_recover + 0.2·failures`, `τ_reassign ×0.5` (take over orphaned goals readily) |
//! | R5 recovering | `recovering` | `ρ_recover = max(ρ_recover, 0.8)` (it slowed too, `v_max ×0.85` and `α_safe ×1.2`, until measured: with UAV 3 lost at step 40 on seeds 1–100 that cost 28 steps, 159.8 against 131.6, and two completions, 95 against 97, for no collision avoided, 0 either way, and the same minimum separation, 0.21; `docs/evaluation.md`) |
//! | R6 squeeze | `stalled`: short of its goal, no progress for 3 s, no parked neighbour to swap goals with and no other UAV within 2.5·α_safe (`supervisor::stall`) | `α_safe ×0.8`, `v_max ×0.5` (through a gap the full margin closes, slowly; undone once it moves; the supervisor floors `α_safe` at `2.5·uav_radius`, so two discs never touch) |
//! | clamp | always | each entry into `[min, max]` of [`EtaBounds`] |
//!
//! Default bounds: `α_safe ∈ [0.05, 0.6]`, `α_avoid ∈ [0, 5]`, `v_max ∈ [0.05, 1]`,
//! `τ_comm ∈ [0.5, 10]`, `τ_reassign ∈ [0.005, 0.5]`, `ρ_recover ∈ [0, 1]`.

use crate::{MothershipError, Result};

/// The η vector: the same type the fleet file's `[guidance]` holds and the bridge flies with, so
/// the defaults, field names and order exist once.
pub use laei_config::Guidance as Eta;

/// Closed intervals each η entry is clamped to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EtaBounds {
    pub min: Eta,
    pub max: Eta,
}

impl Default for EtaBounds {
    /// [`Eta::MIN`] ..= [`Eta::MAX`]: the range every bridge accepts.
    fn default() -> Self {
        Self {
            min: Eta::MIN,
            max: Eta::MAX,
        }
    }
}

/// What the mothership knows about one UAV's situation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UavContext {
    /// Link quality in `[0, 1]` (1 = perfect).
    pub link_quality: f64,
    /// Neighbours closer than `2·α_safe`.
    pub neighbours_within_2_alpha: usize,
    /// Task progress in `[0, 1]` (1 = at the goal).
    pub progress: f64,
    /// UAVs of the swarm currently failed.
    pub failures_in_swarm: usize,
    /// A recovery plan is being executed.
    pub recovering: bool,
    /// Short of its goal and not getting closer, with no parked neighbour to swap goals with.
    pub stalled: bool,
}

impl Default for UavContext {
    fn default() -> Self {
        Self {
            link_quality: 1.0,
            neighbours_within_2_alpha: 0,
            progress: 0.0,
            failures_in_swarm: 0,
            recovering: false,
            stalled: false,
        }
    }
}

/// Link quality below which R1 applies.
pub const LINK_POOR: f64 = 0.5;
/// Neighbour count from which R2 applies.
pub const CONGESTED_NEIGHBOURS: usize = 2;
/// Progress from which R3 applies.
pub const FINAL_APPROACH: f64 = 0.9;

fn unit(name: &'static str, v: f64) -> Result<()> {
    if (0.0..=1.0).contains(&v) {
        Ok(())
    } else {
        Err(MothershipError::InvalidParameter {
            name,
            value: v,
            reason: "must be in [0, 1]",
        })
    }
}

fn finite_eta(what: &'static str, e: &Eta) -> Result<()> {
    match e.to_array().into_iter().find(|v| !v.is_finite()) {
        Some(value) => Err(MothershipError::InvalidParameter {
            name: what,
            value,
            reason: "every entry must be finite",
        }),
        None => Ok(()),
    }
}

/// [`recommend_with_bounds`] with [`EtaBounds::default`].
pub fn recommend(base: &Eta, ctx: &UavContext) -> Result<Eta> {
    recommend_with_bounds(base, ctx, &EtaBounds::default())
}

/// Applies the rule table of the module docs to `base` and clamps to `bounds`. Errors on a
/// non-finite base or bounds, `min > max`, or `link_quality`/`progress` outside `[0, 1]`/NaN.
pub fn recommend_with_bounds(base: &Eta, ctx: &UavContext, bounds: &EtaBounds) -> Result<Eta> {
    finite_eta("base eta", base)?;
    finite_eta("eta bounds (min)", &bounds.min)?;
    finite_eta("eta bounds (max)", &bounds.max)?;
    if let Some((lo, _)) = bounds
        .min
        .to_array()
        .into_iter()
        .zip(bounds.max.to_array())
        .find(|(lo, hi)| lo > hi)
    {
        return Err(MothershipError::InvalidParameter {
            name: "eta bounds",
            value: lo,
            reason: "min exceeds max",
        });
    }
    unit("link_quality", ctx.link_quality)?;
    unit("progress", ctx.progress)?;

    let mut e = *base;
    // R1 poor link.
    if ctx.link_quality < LINK_POOR {
        let d = (LINK_POOR - ctx.link_quality) / LINK_POOR;
        e.alpha_safe *= 1.0 + 0.5 * d;
        e.tau_comm *= 1.0 + d;
        e.v_max *= 1.0 - 0.4 * d;
    }
    // R2 congestion.
    if ctx.neighbours_within_2_alpha >= CONGESTED_NEIGHBOURS {
        let c = ((ctx.neighbours_within_2_alpha - 1).min(4)) as f64 / 4.0;
        e.alpha_avoid *= 1.0 + c;
        e.alpha_safe *= 1.0 + 0.25 * c;
        e.v_max *= 1.0 - 0.3 * c;
    }
    // R3 final approach.
    if ctx.progress >= FINAL_APPROACH {
        e.tau_reassign *= 2.0;
        e.v_max *= 0.8;
    }
    // R4 failures in the swarm.
    if ctx.failures_in_swarm >= 1 {
        e.rho_recover += 0.2 * ctx.failures_in_swarm.min(5) as f64;
        e.tau_reassign *= 0.5;
    }
    // R5 recovering.
    if ctx.recovering {
        e.rho_recover = e.rho_recover.max(0.8);
    }
    // R6 squeeze.
    if ctx.stalled {
        e.alpha_safe *= 0.8;
        e.v_max *= 0.5;
    }
    let (lo, hi) = (bounds.min, bounds.max);
    Ok(Eta {
        alpha_safe: e.alpha_safe.clamp(lo.alpha_safe, hi.alpha_safe),
        alpha_avoid: e.alpha_avoid.clamp(lo.alpha_avoid, hi.alpha_avoid),
        v_max: e.v_max.clamp(lo.v_max, hi.v_max),
        tau_comm: e.tau_comm.clamp(lo.tau_comm, hi.tau_comm),
        tau_reassign: e.tau_reassign.clamp(lo.tau_reassign, hi.tau_reassign),
        rho_recover: e.rho_recover.clamp(lo.rho_recover, hi.rho_recover),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn rec(ctx: UavContext) -> Eta {
        recommend(&Eta::default(), &ctx).expect("valid context")
    }

    #[test]
    fn nominal_context_changes_nothing() {
        assert_eq!(rec(UavContext::default()), Eta::default());
    }

    #[test]
    fn each_rule_moves_the_right_parameter() {
        let b = Eta::default();
        let poor = rec(UavContext {
            link_quality: 0.1,
            ..Default::default()
        });
        assert!(
            poor.alpha_safe > b.alpha_safe && poor.tau_comm > b.tau_comm && poor.v_max < b.v_max
        );
        assert_eq!(
            (poor.alpha_avoid, poor.tau_reassign, poor.rho_recover),
            (b.alpha_avoid, b.tau_reassign, b.rho_recover)
        );
        let worse = rec(UavContext {
            link_quality: 0.0,
            ..Default::default()
        });
        assert!(worse.tau_comm > poor.tau_comm && worse.v_max < poor.v_max);

        let crowd = rec(UavContext {
            neighbours_within_2_alpha: 3,
            ..Default::default()
        });
        assert!(
            crowd.alpha_avoid > b.alpha_avoid
                && crowd.alpha_safe > b.alpha_safe
                && crowd.v_max < b.v_max
        );
        assert_eq!(crowd.tau_comm, b.tau_comm);
        assert_eq!(
            rec(UavContext {
                neighbours_within_2_alpha: 1,
                ..Default::default()
            }),
            b
        );

        let near = rec(UavContext {
            progress: 0.95,
            ..Default::default()
        });
        assert!(near.tau_reassign > b.tau_reassign && near.v_max < b.v_max);
        assert_eq!(near.alpha_safe, b.alpha_safe);

        let fail = rec(UavContext {
            failures_in_swarm: 1,
            ..Default::default()
        });
        assert!(fail.rho_recover > b.rho_recover && fail.tau_reassign < b.tau_reassign);
        assert_eq!(fail.v_max, b.v_max);

        let squeeze = rec(UavContext {
            stalled: true,
            ..Default::default()
        });
        assert!(squeeze.alpha_safe < b.alpha_safe && squeeze.v_max < b.v_max);
        assert_eq!(
            (squeeze.alpha_avoid, squeeze.tau_comm, squeeze.tau_reassign),
            (b.alpha_avoid, b.tau_comm, b.tau_reassign)
        );
        let recov = rec(UavContext {
            recovering: true,
            ..Default::default()
        });
        assert!(recov.rho_recover >= 0.8);
        assert_eq!(
            (recov.v_max, recov.alpha_safe),
            (b.v_max, b.alpha_safe),
            "a recovery does not slow the swarm (measured: no collision avoided)"
        );
    }

    #[test]
    fn bad_context_is_rejected() {
        let b = Eta::default();
        for q in [f64::NAN, -0.1, 1.1, f64::INFINITY] {
            assert!(
                recommend(
                    &b,
                    &UavContext {
                        link_quality: q,
                        ..Default::default()
                    }
                )
                .is_err()
            );
            assert!(
                recommend(
                    &b,
                    &UavContext {
                        progress: q,
                        ..Default::default()
                    }
                )
                .is_err()
            );
        }
        assert!(
            recommend(
                &Eta {
                    v_max: f64::NAN,
                    ..b
                },
                &UavContext::default()
            )
            .is_err()
        );
        let mut bounds = EtaBounds::default();
        bounds.min.v_max = 2.0;
        assert!(recommend_with_bounds(&b, &UavContext::default(), &bounds).is_err());
    }

    proptest! {
        #[test]
        fn results_stay_within_bounds(
            q in 0.0..=1.0f64, n in 0usize..50, prog in 0.0..=1.0f64, f in 0usize..10, rc in any::<bool>(), st in any::<bool>(),
            scale in 0.01..100.0f64,
        ) {
            let base = Eta {
                alpha_safe: 0.15 * scale, alpha_avoid: scale, v_max: 0.3 * scale,
                tau_comm: 2.0 * scale, tau_reassign: 0.05 * scale, rho_recover: (0.1 * scale).min(1.0),
            };
            let ctx = UavContext { link_quality: q, neighbours_within_2_alpha: n, progress: prog, failures_in_swarm: f, recovering: rc, stalled: st };
            let e = recommend(&base, &ctx).expect("valid");
            let bd = EtaBounds::default();
            for ((v, lo), hi) in e.to_array().into_iter().zip(bd.min.to_array()).zip(bd.max.to_array()) {
                prop_assert!(v >= lo && v <= hi, "{v} not in [{lo}, {hi}]");
            }
        }
    }
}
