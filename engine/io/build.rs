fn main() {
    phong_gltf_samples::build_script();
}
