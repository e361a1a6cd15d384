//! The font every plot draws its text with (DejaVu Sans, `assets/fonts`, with
//! its licence), embedded in the binary so that no system font or fontconfig
//! is needed: plotters' `ab_glyph` backend reads it from memory. Also the
//! number format of tick labels.
use plotters::style::{register_font, FontStyle};
use std::sync::Once;

/// The TrueType file itself.
pub const DEJAVU_SANS: &[u8] = include_bytes!("DejaVuSans.ttf");

/// Make the embedded font plotters' "sans-serif" (idempotent, thread-safe).
pub fn register() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The bytes are a valid TrueType file (checked by the test below).
        register_font("sans-serif", FontStyle::Normal, DEJAVU_SANS).ok();
    });
}

/// A tick label of at most four significant digits, in exponent form when
/// the number would otherwise be long.
pub fn tick(v: f64) -> String {
    let a = v.abs();
    if a == 0.0 {
        "0".into()
    } else if !(1e-2..1e4).contains(&a) {
        format!("{v:.1e}")
    } else {
        let s = format!("{v:.3}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

/// Test helpers: render into memory and look at the pixels.
#[cfg(test)]
pub mod testing {
    /// Pixels of a `w × h` RGB buffer in rows `y0..y1` that are not near white.
    pub fn dark_pixels(rgb: &[u8], w: usize, y0: usize, y1: usize) -> usize {
        rgb[3 * w * y0..3 * w * y1]
            .chunks(3)
            .filter(|p| p.iter().all(|&c| c < 128))
            .count()
    }

    /// The renders with and without text differ, and the title band (rows
    /// `y0..y1`, above the plot frame) holds glyphs only with text: at least 50
    /// more dark pixels. (A textless chart starts higher, so its frame may
    /// reach the band: hence a margin, not zero.)
    pub fn assert_title_drawn(with: &[u8], without: &[u8], w: usize, y0: usize, y1: usize) {
        assert_ne!(with, without);
        let (a, b) = (
            dark_pixels(with, w, y0, y1),
            dark_pixels(without, w, y0, y1),
        );
        assert!(a > b + 50, "dark title pixels: {a} with text, {b} without");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_font_is_in_the_binary_and_parses() {
        // A TrueType file starts with the sfnt version 0x00010000.
        assert_eq!(&DEJAVU_SANS[..4], &[0, 1, 0, 0]);
        assert!(DEJAVU_SANS.len() > 100_000);
        assert!(register_font("rockcut-test", FontStyle::Normal, DEJAVU_SANS).is_ok());
        register();
    }

    #[test]
    fn ticks_are_short() {
        assert_eq!(tick(0.0), "0");
        assert_eq!(tick(1.5), "1.5");
        assert_eq!(tick(250.0), "250");
        assert_eq!(tick(1.5e-4), "1.5e-4");
    }
}
