/// A saturated colour per agent id, stable across frames, logs and pictures.
pub fn agent_rgb(id: i64) -> [u8; 3] {
    // Golden-angle hue steps keep neighbouring ids apart.
    let hue = (id as f64 * 137.507_764).rem_euclid(360.0) / 60.0;
    let x = 1.0 - (hue % 2.0 - 1.0).abs();
    let (r, g, b) = match hue as u32 {
        0 => (1.0, x, 0.0),
        1 => (x, 1.0, 0.0),
        2 => (0.0, 1.0, x),
        3 => (0.0, x, 1.0),
        4 => (x, 0.0, 1.0),
        _ => (1.0, 0.0, x),
    };
    let q = |v: f64| (v * 255.0).round() as u8;
    [q(r), q(g), q(b)]
}
