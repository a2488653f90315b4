use super::*;
use velofcn_geom::{CellLabel, Projector, bev_iou, fill_targets};
use velofcn_msgs::{BOX_MAP_PLANES, FrameHeader};

/// A simulated frame, its point map and the maps a perfect network would give for it.
fn perfect_frame(seed: u64) -> (velofcn_sim::SimFrame, velofcn_geom::PointMap, Vec<f32>) {
    let frame = velofcn_sim::Simulator::new(velofcn_sim::SimConfig::default(), seed)
        .unwrap()
        .frame(0);
    let c = PipelineConfig::default();
    let (map, _) = Projector::new(c.projection).unwrap().project(&frame.points);
    let n = map.rows * map.cols;
    let mut labels = vec![CellLabel::Empty; n];
    let mut boxes = vec![0.0; BOX_MAP_PLANES * n];
    let mut owner = vec![0; n];
    let (obj, rest) = boxes.split_at_mut(2 * n);
    let (code, heading) = rest.split_at_mut(24 * n);
    heading.fill(0.5);
    let (cars, ignored) = truth(&frame);
    fill_targets(map.view(), &cars, &ignored, &mut labels, code, &mut owner).unwrap();
    for (k, l) in labels.iter().enumerate() {
        let v = f32::from(*l == CellLabel::Vehicle);
        obj[k] = 1.0 - v;
        obj[n + k] = v;
    }
    (frame, map, boxes)
}

/// Cars, and the vans and trucks that are neither positive nor background.
fn truth(frame: &velofcn_sim::SimFrame) -> (Vec<Box3>, Vec<Box3>) {
    use velofcn_kitti::ObjectType::{Car, Truck, Van};
    let of = |kinds: &[velofcn_kitti::ObjectType]| {
        frame
            .objects
            .iter()
            .filter(|o| kinds.contains(&o.kind))
            .map(|o| o.bbox)
            .collect()
    };
    (of(&[Car]), of(&[Van, Truck]))
}

fn view<'a>(map: &'a velofcn_geom::PointMap, boxes: &'a [f32]) -> DetectIn<'a> {
    let h = FrameHeader::new(
        0,
        1,
        map.rows as u32,
        map.cols as u32,
        BOX_MAP_PLANES as u32,
    );
    DetectIn {
        points: map.view(),
        boxes: BoxMapView::new(&h, boxes).unwrap(),
        stamp_s: 0.1,
    }
}

#[test]
fn a_perfect_box_map_gives_the_cars_as_detections_and_tracks() {
    let mut c = PipelineConfig {
        detect: velofcn_detector::DetectConfig::pipeline(),
        ..PipelineConfig::default()
    };
    c.tracker.min_hits = 1;
    let mut task = Detect::new(&c, 1).unwrap();
    let (frame, map, boxes) = perfect_frame(5);
    let (mut dets, mut tracks) = (Box::<Detections>::default(), Box::<Tracks>::default());
    let v = task
        .process(view(&map, &boxes), (&mut dets, &mut tracks))
        .unwrap();
    assert_eq!(v, Verdict::Publish);
    let found = dets.as_slice();
    assert!(!found.is_empty());
    // Every detection is a simulated car, found at BEV IoU 0.5 or better.
    for d in found {
        let b = Box3::new(
            nalgebra::Vector3::new(d.x as f64, d.y as f64, d.z as f64),
            d.length as f64,
            d.width as f64,
            d.height as f64,
            d.yaw as f64,
        );
        let best = truth(&frame)
            .0
            .iter()
            .map(|t| bev_iou(&b, t))
            .fold(0.0, f64::max);
        assert!(best > 0.5, "{d:?} best IoU {best}");
    }
    assert_eq!(tracks.as_slice().len(), found.len());
    assert!(tracks.as_slice().iter().all(|t| t.bbox.score == 1.0));
}

#[test]
fn a_box_map_of_other_dimensions_than_its_point_map_is_rejected() {
    let mut task = Detect::new(&PipelineConfig::default(), 1).unwrap();
    let (_, map, _) = perfect_frame(1);
    let small = vec![0.0; BOX_MAP_PLANES * 4 * 8];
    let h = FrameHeader::new(0, 1, 4, 8, BOX_MAP_PLANES as u32);
    let input = DetectIn {
        points: map.view(),
        boxes: BoxMapView::new(&h, &small).unwrap(),
        stamp_s: 0.0,
    };
    let (mut dets, mut tracks) = (Box::<Detections>::default(), Box::<Tracks>::default());
    let v = task.process(input, (&mut dets, &mut tracks)).unwrap();
    assert!(matches!(v, Verdict::Reject(_)), "{v:?}");
}

#[test]
fn messages_carry_the_library_boxes() {
    let b = Box3::new(nalgebra::Vector3::new(1.0, 2.0, 3.0), 4.0, 1.8, 1.5, 0.25);
    let m = box_msg(&b, 7.5, 42, 0.875, 0.625);
    assert_eq!(
        (m.x, m.y, m.z, m.length, m.width, m.height, m.yaw),
        (1.0, 2.0, 3.0, 4.0, 1.8, 1.5, 0.25)
    );
    assert_eq!(
        (m.score, m.support, m.heading_confidence, m.confidence),
        (7.5, 42, 0.875, 0.625)
    );
}
