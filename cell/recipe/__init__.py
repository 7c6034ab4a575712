"""Recipes: schema, compiled plans of small steps, and the engine that runs them."""
