#![allow(dead_code)]
//! CLEAR-MOT counts (Bernardin & Stiefelhagen 2008) on the ground plane: a track matches a truth object when
//! their centres are within `thr` metres; correspondences of the previous frame are kept while they stay
//! within `thr`; the rest are matched greedily, nearest first.

use std::collections::HashMap;
use velofcn_detector::Track;
use velofcn_geom::Box3;

#[derive(Debug, Default, Clone, Copy)]
pub struct Mot {
    pub gt: usize,
    pub fn_: usize,
    pub fp: usize,
    pub idsw: usize,
    pub matches: usize,
}

impl Mot {
    pub fn mota(&self) -> f64 {
        1.0 - (self.fn_ + self.fp + self.idsw) as f64 / self.gt.max(1) as f64
    }
}

#[derive(Default)]
pub struct MotCounter {
    pub mot: Mot,
    /// The switches seen: (object id, previous track id, new track id).
    pub switches: Vec<(u64, u64, u64)>,
    last: HashMap<u64, u64>,
}

impl MotCounter {
    /// One frame: truth `(object id, box)` and the tracker's output.
    pub fn frame(&mut self, truth: &[(u64, Box3)], tracks: &[Track], thr: f64) {
        let dist = |a: &Box3, b: &Box3| (a.center - b.center).xy().norm();
        let mut gt_used = vec![false; truth.len()];
        let mut tr_used = vec![false; tracks.len()];
        let mut assigned: Vec<(usize, usize)> = Vec::new();
        for (g, (oid, b)) in truth.iter().enumerate() {
            if let Some(&tid) = self.last.get(oid)
                && let Some(t) = tracks.iter().position(|t| t.id == tid)
                && !tr_used[t]
                && dist(b, &tracks[t].bbox) < thr
            {
                gt_used[g] = true;
                tr_used[t] = true;
                assigned.push((g, t));
            }
        }
        let mut pairs = Vec::new();
        for (g, (_, b)) in truth.iter().enumerate() {
            for (t, tr) in tracks.iter().enumerate() {
                let d = dist(b, &tr.bbox);
                if !gt_used[g] && !tr_used[t] && d < thr {
                    pairs.push((d, g, t));
                }
            }
        }
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
        for (_, g, t) in pairs {
            if !gt_used[g] && !tr_used[t] {
                gt_used[g] = true;
                tr_used[t] = true;
                assigned.push((g, t));
            }
        }
        for &(g, t) in &assigned {
            let oid = truth[g].0;
            if let Some(prev) = self.last.insert(oid, tracks[t].id)
                && prev != tracks[t].id
            {
                self.mot.idsw += 1;
                self.switches.push((oid, prev, tracks[t].id));
            }
        }
        self.mot.gt += truth.len();
        self.mot.matches += assigned.len();
        self.mot.fn_ += truth.len() - assigned.len();
        self.mot.fp += tracks.len() - assigned.len();
    }
}
