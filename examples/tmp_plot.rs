fn main() {
    let f = tendon::calib::file::load(std::path::Path::new("calib/test-finger.ron")).unwrap();
    std::fs::write("/tmp/calib.svg", tendon::calib::svg::plot_svg(&f)).unwrap();
}
