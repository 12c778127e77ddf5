"""Analysis of parsed tables: seating and strain, moduli, porosity, permeability."""
