"""Presentation images and animations of a planned cell: ``operators`` renders them (temporary
objects, framing, the overlay), ``present`` draws titles, figures and legends onto a render."""
