#pragma once
// A tiny built-in 5x7 bitmap font for the labels of the quicklooks (colour-bar values, units, the scale bar, the
// north mark): digits, '.', '-', '+', '(', ')', ' ', 'm' and the capitals the labels use. No font files, no
// dependency.

#include <array>
#include <cstdint>
#include <string_view>

#include "io/quicklook.h"

namespace satsplat::io {

// A glyph's cell: 5 columns by 7 rows of pixels, then kGlyphSpacing blank columns before the next one.
inline constexpr int kGlyphWidth = 5;
inline constexpr int kGlyphHeight = 7;
inline constexpr int kGlyphSpacing = 1;

// Whether the font has a glyph for c.
bool HasGlyph(char c);

// Width in pixels of text drawn at an integer magnification (no trailing spacing); height is kGlyphHeight * scale.
int TextWidth(std::string_view text, int scale);

// Draws text with its top-left corner at (x, y), each font pixel a scale x scale square; pixels falling outside
// the image are skipped. Throws (a program error) on a character the font lacks.
void DrawText(RgbImage& image, int x, int y, std::string_view text, int scale, std::array<std::uint8_t, 3> colour);

}  // namespace satsplat::io
