"""Therapy trajectory generator, model-based controller and safety monitor nodes of the swingboard bed."""
