"""The reference study (DEM PSD effects on proppant packs), reproduced: paper (what the
study states), plan, execute, tables, figures, renders, previous (against an earlier
reproduction), readme (+ README.md.j2) and reproduce (the whole, ``reproduce_paper``)."""
