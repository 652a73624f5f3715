//! MobileNetV2 embeddings separate scenes.

use crate::common;

use sm_perceive::embed::{cosine, similarity_matrix, Embedder};

#[test]
fn frames_of_one_scene_are_closer_than_frames_of_different_scenes() {
    let names = [
        "images/motorcycle_left.png",
        "images/motorcycle_right.png",
        "images/coffee.png",
        "images/chelsea.png",
        "rgbd/TUM_color.png",
    ];
    let images: Vec<_> = names.iter().map(|n| common::image(n)).collect();
    let views: Vec<_> = images.iter().map(|i| i.view()).collect();
    let mut embedder = Embedder::load(4).expect("embedder");
    let e = embedder.embed(&views).expect("embed");
    assert_eq!(e.len(), 5);
    assert!(e.iter().all(
        |v| v.len() == 1280 && (v.iter().map(|x| x * x).sum::<f32>().sqrt() - 1.0).abs() < 1e-4
    ));
    let same = cosine(&e[0], &e[1]);
    for (i, other) in e.iter().enumerate().skip(2) {
        let across = cosine(&e[0], other);
        assert!(
            same > across + 0.1,
            "same scene {same}, vs {} {across}",
            names[i]
        );
    }
    let s = similarity_matrix(&[10, 11, 20, 30, 40], &e).expect("matrix");
    assert!((s.matrix[1] - same).abs() < 1e-9);
    // Batch of 4 then 1 equals one at a time.
    let single = Embedder::load(1)
        .expect("embedder")
        .embed(&views[4..])
        .expect("embed");
    assert!(cosine(&single[0], &e[4]) > 0.9999);
}
