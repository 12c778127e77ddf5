"""From LIGGGHTS outputs to physics: parsing (parse), the oedometer curve with seating,
strain and moduli (curve), porosity, permeability, the energy gate, contact overlaps and
the compression-curve quantities a lab reports (compression). Pure functions of tables."""
