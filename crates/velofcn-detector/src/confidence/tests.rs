use super::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The true probability of the synthetic case: logistic in ln(score), 0.5 at score e.
fn truth(s: f64) -> f64 {
    1.0 / (1.0 + (-2.0 * (s.ln() - 1.0)).exp())
}

fn synthetic(n: usize, seed: u64) -> Vec<(f32, bool)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let s = rng.random_range(-3.0f64..5.0).exp();
            (s as f32, rng.random::<f64>() < truth(s))
        })
        .collect()
}

#[test]
fn interpolates_in_log_score_and_clamps_at_the_ends() {
    let e = std::f64::consts::E;
    let t = ConfidenceConfig::new(0.7, &[(1.0, 0.1), (e * e, 0.5), (100.0, 0.9)]).unwrap();
    assert!((t.confidence(e as f32, 0.0) - 0.3).abs() < 1e-6);
    assert_eq!(t.confidence(0.5, 0.0), 0.1f32);
    assert_eq!(t.confidence(1.0, 0.0), 0.1f32);
    assert_eq!(t.confidence(1000.0, 0.0), 0.9f32);
    assert_eq!(t.confidence(100.0, 0.0), 0.9f32);
    assert_eq!(t.confidence(f32::NAN, 0.0), 0.1f32);
    assert_eq!(t.confidence(0.0, 0.0), 0.1f32);
    assert_eq!(t.confidence(f32::INFINITY, 0.0), 0.9f32);
    assert!(t.is_calibrated());
}

#[test]
fn without_a_table_the_fallback_is_clamped() {
    let t = ConfidenceConfig::default();
    assert!(!t.is_calibrated() && t.validate().is_ok());
    assert_eq!(t.confidence(37.0, 0.8), 0.8);
    assert_eq!(t.confidence(37.0, 1.5), 1.0);
    assert_eq!(t.confidence(37.0, f32::NAN), 0.0);
}

/// Fitted on samples whose true probability is known, the table is monotone, in [0, 1] for any score, and
/// within 0.06 of the truth over the bulk of the scores.
#[test]
fn fit_recovers_a_known_probability_and_is_monotone() {
    let mut samples = synthetic(40_000, 3);
    let t = ConfidenceConfig::fit(&mut samples, 12, 0.7).unwrap();
    assert!(t.validate().is_ok());
    assert!((2..=12).contains(&t.scores().len()), "{t:?}");
    let mut last = 0.0f32;
    for i in -400..=800 {
        let s = (f64::from(i) / 100.0).exp() as f32;
        let c = t.confidence(s, 0.0);
        assert!(
            (0.0..=1.0).contains(&c) && c >= last,
            "score {s}: {c} after {last}"
        );
        last = c;
    }
    let mut worst = 0.0f64;
    for i in -20..=40 {
        let s = (f64::from(i) / 10.0).exp();
        worst = worst.max((f64::from(t.confidence(s as f32, 0.0)) - truth(s)).abs());
    }
    assert!(worst < 0.06, "largest error {worst}: {t:?}");
}

#[test]
fn fit_pools_violators_and_skips_unusable_scores() {
    // Two bins out of order (more hits in the lower one): pooled to one rate.
    let mut s: Vec<(f32, bool)> = (0..100).map(|i| (1.0, i < 60)).collect();
    s.extend((0..100).map(|i| (10.0, i < 40)));
    s.push((f32::NAN, true));
    s.push((0.0, true));
    let t = ConfidenceConfig::fit(&mut s, 2, 0.5).unwrap();
    let c = t.confidences();
    assert_eq!(c.len(), 2);
    assert!(
        (c[0] - c[1]).abs() < 1e-12 && (c[0] - 0.5).abs() < 0.01,
        "{c:?}"
    );
    assert_eq!(t.bev_iou(), 0.5);
    // One score only: two knots of one rate.
    let mut one = vec![(3.0f32, true); 10];
    let t = ConfidenceConfig::fit(&mut one, 4, 0.7).unwrap();
    assert_eq!(t.scores().len(), 2);
    assert_eq!(t.confidence(3.0, 0.0), t.confidence(300.0, 0.0));
    assert_eq!(
        ConfidenceConfig::fit(&mut [(f32::NAN, true)], 4, 0.7),
        Err(TableError::NoSamples)
    );
    assert_eq!(
        ConfidenceConfig::fit(&mut one, 17, 0.7),
        Err(TableError::Knots(17))
    );
}

#[test]
fn validation_rejects_bad_tables_and_names_the_field() {
    let cases: [(&[(f64, f64)], &str); 5] = [
        (&[(1.0, 0.5), (2.0, 0.4)], "non-decreasing"),
        (&[(1.0, 0.1), (1.0, 0.4)], "strictly increasing"),
        (&[(0.0, 0.1), (1.0, 0.4)], "> 0"),
        (&[(1.0, 0.1), (2.0, 1.4)], "[0, 1]"),
        (&[(1.0, 0.1)], "at least 2"),
    ];
    for (knots, why) in cases {
        let e = ConfidenceConfig::new(0.7, knots).unwrap_err().to_string();
        assert!(
            e.contains("confidence.") && e.contains(why),
            "{knots:?}: {e}"
        );
    }
    assert!(ConfidenceConfig::new(0.0, &[]).is_err());
    assert!(ConfidenceConfig::new(0.7, &[]).is_ok());
}

#[test]
fn toml_round_trips_and_unequal_or_long_tables_fail() {
    let t: ConfidenceConfig =
        toml::from_str("bev_iou = 0.7\nscore = [1.0, 5.0, 20.0]\nconfidence = [0.1, 0.4, 0.8]\n")
            .unwrap();
    assert_eq!(t.scores(), [1.0, 5.0, 20.0]);
    assert_eq!(t.confidences(), [0.1, 0.4, 0.8]);
    let back: ConfidenceConfig = toml::from_str(&toml::to_string(&t).unwrap()).unwrap();
    assert_eq!(back, t);
    let unequal: ConfidenceConfig =
        toml::from_str("score = [1.0, 5.0]\nconfidence = [0.1]\n").unwrap();
    assert!(unequal.validate().is_err());
    let long = format!("score = [{}]\n", vec!["1.0"; 17].join(", "));
    assert!(toml::from_str::<ConfidenceConfig>(&long).is_err());
    assert!(toml::from_str::<ConfidenceConfig>("knots = 3\n").is_err());
}

#[test]
fn the_shipped_table_is_valid_and_monotone() {
    let t = ConfidenceConfig::pipeline();
    assert!(t.validate().is_ok() && t.is_calibrated() && t.bev_iou() == 0.7);
    // The weakest detections are almost never cars, the strongest almost always (seed 11: 5% and 94%).
    let (lo, hi) = (t.confidence(0.04, 0.0), t.confidence(155.0, 0.0));
    assert!(lo < 0.05 && hi > 0.9, "{lo} {hi}");
}

/// Hand-computed: 4 cars; confidences 0.9 (true), 0.8 (false), 0.7 (true), 0.4 (true), 0.2 (false).
/// Keeping down to 0.9: F1 = 2/5; 0.8: 2/6; 0.7: 4/7; 0.4: 6/8 (best); 0.2: 6/9.
#[test]
fn the_f1_gate_is_the_threshold_with_the_best_f1() {
    let mut s = [
        (0.2, false),
        (0.9, true),
        (0.4, true),
        (0.8, false),
        (0.7, true),
    ];
    let g = f1_gate(&mut s, 4).unwrap();
    assert_eq!(g.min_confidence, 0.4);
    assert_eq!((g.kept, g.true_kept), (4, 3));
    assert!((g.f1 - 0.75).abs() < 1e-12, "{g:?}");
    assert!((g.precision - 0.75).abs() < 1e-12 && (g.recall - 0.75).abs() < 1e-12);
    assert_eq!(s[0], (0.9, true), "sorted, highest first");
}

/// Ties go together: a threshold cannot split equal confidences. No true sample: no gate.
#[test]
fn the_f1_gate_keeps_ties_together_and_needs_a_true_sample() {
    // 1 car. Threshold 0.9 keeps (0.9 true, 0.9 false): F1 = 2/3; 0.5 keeps all three: 2/4.
    let mut s = [(0.9, true), (0.5, false), (0.9, false)];
    let g = f1_gate(&mut s, 1).unwrap();
    assert_eq!((g.min_confidence, g.kept), (0.9, 2));
    assert!(f1_gate(&mut [(0.3, false)], 2).is_none());
    assert!(f1_gate(&mut [], 2).is_none());
}
