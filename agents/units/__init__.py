"""What is identified, polynomial kin: HONU of any order, complex and sinusoidal units."""
