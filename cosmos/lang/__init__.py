"""The language: grammar and parser (source -> syntax tree), units, and the compiler (-> plan)."""
