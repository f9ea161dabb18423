"""gate.py --promote records its decision inside LOG.md's "Gate decisions" section, not after later sections."""
import gate as G

ENTRY = "- 2026-12-22 12:00 gate `x.safetensors` vs shipped: NOT promoted [...]\n"


def test_entry_goes_to_the_end_of_its_section_when_sections_follow():
    text = ("# Training log\n\n## Runs\nrow\n\n" + G.GATE_HEAD + "\n- old one\n\n- old two\n\n"
            "## Resuming (next session)\nresume text\n")
    out = G.add_gate_entry(text, ENTRY)
    assert out.index("- old two") < out.index(ENTRY.strip()) < out.index("## Resuming")
    assert out.endswith("resume text\n")
    assert out.count(G.GATE_HEAD) == 1
    # nothing else changes
    assert out.replace(ENTRY, "") == text


def test_entry_is_appended_when_the_section_is_last_or_missing():
    last = "# Training log\n\n" + G.GATE_HEAD + "\n- old\n"
    assert G.add_gate_entry(last, ENTRY) == last + ENTRY
    missing = "# Training log\n\n## Runs\nrow\n"
    out = G.add_gate_entry(missing, ENTRY)
    assert out == missing + "\n" + G.GATE_HEAD + "\n" + ENTRY
