//! Crops and enlarges part of a PNG (nearest neighbour), to look at pixels: crop_png IN OUT X Y W H SCALE
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let img = image::open(&a[1]).unwrap().to_rgb8();
    let p = |i: usize| a[i].parse::<u32>().unwrap();
    let (x, y, w, h, s) = (p(3), p(4), p(5), p(6), p(7));
    let mut out = image::RgbImage::new(w * s, h * s);
    for (ox, oy, px) in out.enumerate_pixels_mut() {
        *px = *img.get_pixel((x + ox / s).min(img.width() - 1), (y + oy / s).min(img.height() - 1));
    }
    out.save(&a[2]).unwrap();
}
