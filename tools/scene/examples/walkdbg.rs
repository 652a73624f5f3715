fn main() {
    let layout = sm_scene::random_layout(3);
    let model = sm_scene::SceneModel::from_layout(&layout).unwrap();
    let photos = sm_scene::texture::Photos::load(std::path::Path::new("data/images")).unwrap();
    let cam = sm_scene::Camera::default_for(80, 60);
    let r = sm_scene::Renderer::new(&model, &photos, cam, 0.05, 7);
    let n: usize = std::env::args().nth(1).map(|s| s.parse().unwrap()).unwrap_or(90);
    let w = sm_scene::trajectory::plan_walk(&model, &r.faces, &cam, n, 7);
    println!("step {} len {} glances {}", w.step_m, w.length_m, w.wall_glances);
    for (i, p) in w.world_from_camera.iter().enumerate() {
        println!("{i} {:.2} {:.2} {:.2}", p.trans[0], p.trans[1], p.trans[2]);
    }
}
