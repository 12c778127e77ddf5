"""What the reference study states, as printed, and the names the reproduction gives
its packs and contact models. Everything the README sets beside our numbers comes from
here or from the case files, never from the README's text."""
from __future__ import annotations

MM = 1e-3
PACKS = ("0p5mm", "0p7mm", "2mm", "gap_graded")
UNIFORM = ("0p5mm", "0p7mm", "2mm")
MODELS = ("hertz", "linear")
PACK_LABELS = {"0p5mm": "0.5 mm", "0p7mm": "0.7 mm", "2mm": "2 mm",
               "gap_graded": "50 % 0.5 mm + 50 % 2 mm"}
MODEL_LABELS = {"hertz": "Hertz", "linear": "linear"}

STUDY_TITLE = ("DEM-Based Analysis to Reveal the Effects of Particle Size Distribution on "
               "Deformational Behavior of Particulate Packs")

# Table 3: pack -> initial porosity, initial void ratio, final porosity, final void
# ratio, initial K (mm^2), final K (mm^2), reduction (%)
STUDY_TABLE3 = {
    "0p5mm": ("0.407", "0.69", "0.359", "0.56", "2.63e-4", "1.57e-4", "40.3"),
    "0p7mm": ("0.407", "0.69", "0.362", "0.57", "5.22e-4", "3.17e-4", "39.2"),
    "2mm": ("0.407", "0.69", "0.364", "0.57", "4.26e-3", "2.66e-3", "37.5"),
    "gap_graded": ("0.323", "0.48", "0.27", "0.37", "2.61e-4", "1.35e-4", "48.2"),
}
STUDY_LAB_MODULUS_MPA = 450.0      # section 2.2.1: slope of the lab curve
STUDY_LAB_POROSITY = 0.40          # lab specimen (void ratio 0.65)
STUDY_CELL_MM = (75.0, 25.0)       # diameter, height
STUDY_HERTZ_BEST_E = 32e9          # Fig. 13
STUDY_PLATE_SPEED_MM_S = 200.0     # the study's plate speed over its 25 mm specimen
STUDY_PACKING_PRESSURE_PA = {"hertz": 4e6, "linear": 150e3}   # material genesis
_UNIFORM_REDUCTIONS = sorted(STUDY_TABLE3[p][6] for p in UNIFORM)
STUDY_CLAIMS = {
    "hertz_uniform": "Hertz: the 2 mm pack is softer than the 0.5 and 0.7 mm packs (Fig. 16)",
    "hertz_gap": "Hertz: the gap-graded pack is stiffer than the uniform 0.7 mm pack (Fig. 17)",
    "linear_uniform": "linear: the uniform packs respond alike (Fig. 14)",
    "linear_gap": "linear: the gap-graded and the 0.7 mm packs respond alike (Fig. 15)",
    "denser": (f"the gap-graded pack is the densest (Table 3: porosity "
               f"{STUDY_TABLE3['gap_graded'][0]} against {STUDY_TABLE3['0p7mm'][0]})"),
    "permeability": (f"the gap-graded pack loses the most permeability (Table 3: "
                     f"{STUDY_TABLE3['gap_graded'][6]} % against "
                     f"{_UNIFORM_REDUCTIONS[0]}-{_UNIFORM_REDUCTIONS[-1]} %)"),
}
