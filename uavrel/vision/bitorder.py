"""An order of the 256 ORB tests for descriptor bit selection, learned on rendered views.

``sensors.common_view.descriptor_bit_order: learned`` keeps the first ``descriptor_bits`` tests of
:data:`LEARNED`: greedily by how well a test separates true correspondences from unrelated pairs
(P(differ | unrelated) - P(differ | true), from geometric ground truth), skipping tests correlated
with ones already taken. Made by (training scene seed 1001, kept apart from the scenarios and the
bench)::

    OPENBLAS_NUM_THREADS=1 python tools/select_descriptor_bits.py --pairs 60 --seed 1001

Test b is bit b % 8 of descriptor byte b // 8 (OpenCV's packing).
"""

from __future__ import annotations

LEARNED: tuple[int, ...] = (
    235, 126, 226, 174, 179, 234, 237,  70,  53, 103,  60,  93, 242, 165, 101, 200,
    166, 176, 139, 132,  39, 181,  16, 117, 175, 199,  67, 252,  30,  57, 108,  75,
    232, 202, 107, 148, 109, 217,  54,  33, 186, 154, 168,  92,  15,  42,  80,   8,
     31, 145, 159,  66,  77, 188,  62, 144,  98,  17,  20,  28,  88, 193, 104, 146,
      4, 156,  49, 236, 122, 189,   9, 185,  58, 134, 124,   5,  97,  84, 149,  27,
     99,  65, 133, 210,  22,  59, 128, 187, 177, 201, 119, 140, 143, 100,  64, 137,
     63, 141,  94,  37, 110,  68,  10, 206,  25,  48, 127,  19,  83,  40, 105, 150,
     85, 191,  13,  55,  81, 138, 183, 190,   1,  86, 147, 224, 208, 136, 116, 152,
    167, 207, 129, 203,  21, 130, 114, 169, 102, 178,  52,  95, 254,  18, 155, 213,
    157, 204, 135, 238,  72, 225, 196, 192, 123, 125,  29, 153, 171, 162,  61,  90,
     82,  36, 158, 115, 160, 112, 198, 164, 243,  11, 180, 170,   7,  89, 209, 244,
     91, 131,  43,  51,   6, 246, 121, 255, 142, 223, 118, 182,  47,  79,  26,  38,
    161,  35,  23,  76, 106, 195,  78, 163, 151,  41, 214,  44, 184, 239,  32, 249,
    172, 218,   2,  87, 113,  96,  24, 111, 229,  71, 250,   0, 194, 216, 212,  73,
     12, 233, 231, 197,  50, 222, 253, 120,  74,  46, 247, 227,  45,  14,  56, 241,
    215, 205, 228, 245, 211, 221, 220, 240, 219, 248,   3, 251,  69, 230,  34, 173,
)

assert sorted(LEARNED) == list(range(256))
