"""Exports of a count (count.json) to drawing, BIM and table formats: DXF elevation, IFC4 model, building CSV."""
