"""The camera twin: scene description, reflectance, renderers, sensor model."""
