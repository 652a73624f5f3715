use sm_align::camera::{project, unproject, DepthView};
use sm_align::kabsch::from_mat4;
use sm_align::matching::FeatureCache;
use sm_messages::CameraIntrinsics;
use sm_scene::SceneDir;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let dir = SceneDir::open(&args[1]).unwrap();
    let cam = dir.camera();
    let k = CameraIntrinsics { fx: cam.fx, fy: cam.fy, cx: cam.cx, cy: cam.cy, width: cam.width, height: cam.height };
    let poses = dir.poses().unwrap().unwrap();
    let mut cache = FeatureCache::load(Default::default()).unwrap();
    let pairs: Vec<(u64, u64)> = args[2..].iter().map(|s| { let mut it = s.split(','); (it.next().unwrap().parse().unwrap(), it.next().unwrap().parse().unwrap()) }).collect();
    for (a, b) in pairs {
        let m = cache.match_pair(a, b, |i| {
            let img = dir.frame(i as usize).unwrap();
            Ok(sm_perceive::RgbImage::new(img.width(), img.height(), img.into_raw()).unwrap())
        }).unwrap();
        let da = dir.gt_depth(a as usize).unwrap().unwrap();
        let dv = DepthView::new(k.width, k.height, &da).unwrap();
        let ta = from_mat4(&poses[a as usize].world_from_camera).unwrap();
        let tb = from_mat4(&poses[b as usize].world_from_camera).unwrap();
        let b_from_a = tb.inverse() * ta;
        let mut errs: Vec<f64> = m.iter().filter_map(|(pa, pb, _)| {
            let z = dv.sample(pa[0] as f64, pa[1] as f64)?;
            let q = b_from_a * unproject(&k, pa[0] as f64, pa[1] as f64, z);
            let uv = project(&k, &q)?;
            Some(((uv[0] - pb[0] as f64).powi(2) + (uv[1] - pb[1] as f64).powi(2)).sqrt())
        }).collect();
        errs.sort_by(f64::total_cmp);
        let n = errs.len();
        let within = |t: f64| errs.iter().filter(|e| **e < t).count() as f64 / n.max(1) as f64;
        println!("{a}-{b}: {} matches, <2px {:.2} <5px {:.2} <20px {:.2} median {:.1}", n, within(2.0), within(5.0), within(20.0), errs.get(n/2).copied().unwrap_or(-1.0));
    }
}
