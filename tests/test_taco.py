import pytest

from wastesort.world.taco import (
    TACO_CATEGORIES,
    TACO_TO_KIND,
    TacoCategory,
    taco_bin,
    taco_kind,
    taco_material,
)
from wastesort.world.taxonomy import KIND_MATERIAL, KINDS, MATERIAL_BIN, Bin, Material

BY_NAME = {c.name: c for c in TACO_CATEGORIES}


def test_sixty_categories_with_ids_one_to_sixty():
    assert len(TACO_CATEGORIES) == 60
    assert [c.id for c in TACO_CATEGORIES] == list(range(1, 61))
    assert len({c.name for c in TACO_CATEGORIES}) == 60


def test_twenty_eight_supercategories():
    assert len({c.supercategory for c in TACO_CATEGORIES}) == 28


@pytest.mark.parametrize(
    "cat",
    [
        TacoCategory(1, "Aluminium foil", "Aluminium foil"),
        TacoCategory(6, "Clear plastic bottle", "Bottle"),
        TacoCategory(13, "Drink can", "Can"),
        TacoCategory(38, "Six pack rings", "Plastic bag & wrapper"),
        TacoCategory(49, "Plastic glooves", "Plastic glooves"),
        TacoCategory(59, "Unlabeled litter", "Unlabeled litter"),
        TacoCategory(60, "Cigarette", "Cigarette"),
    ],
)
def test_known_entries_spelled_as_taco(cat):
    assert BY_NAME[cat.name] == cat


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        ("Metal bottle cap", Bin.METAL),
        ("Plastic bottle cap", Bin.PLASTIC),
        ("Plastified paper bag", Bin.PLASTIC),
        ("Paper bag", Bin.PAPER),
        ("Paper cup", Bin.PAPER),
        ("Foam cup", Bin.PLASTIC),
        ("Glass cup", Bin.GLASS),
        ("Aluminium blister pack", Bin.METAL),
        ("Carded blister pack", Bin.PLASTIC),
        ("Paper straw", Bin.PAPER),
        ("Plastic straw", Bin.PLASTIC),
        ("Drink can", Bin.METAL),
        ("Aerosol", Bin.METAL),
        ("Broken glass", Bin.GLASS),
        ("Toilet tube", Bin.PAPER),
        ("Squeezable tube", Bin.PLASTIC),
        ("Battery", Bin.RESIDUAL),
        ("Food waste", Bin.RESIDUAL),
        ("Shoe", Bin.RESIDUAL),
        ("Rope & strings", Bin.RESIDUAL),
        ("Cigarette", Bin.RESIDUAL),
        ("Unlabeled litter", Bin.RESIDUAL),
    ],
)
def test_named_examples(name, expected):
    assert taco_bin(name, BY_NAME[name].supercategory) is expected


def test_supercategory_is_the_fallback():
    # "Disposable food container" names no material; its super-category does.
    assert taco_bin("Disposable food container") is Bin.RESIDUAL
    assert taco_bin("Disposable food container", "Plastic container") is Bin.PLASTIC


def test_every_category_gets_a_bin_and_material_words_never_fall_to_residual():
    for c in TACO_CATEGORIES:
        b = taco_bin(c.name, c.supercategory)
        assert isinstance(b, Bin)
        if any(w in c.name.lower() for w in ("plastic", "paper", "metal", "glass")):
            assert b is not Bin.RESIDUAL, c.name


def test_bin_counts_are_plausible():
    counts = {b: 0 for b in Bin}
    for c in TACO_CATEGORIES:
        counts[taco_bin(c.name, c.supercategory)] += 1
    assert counts[Bin.PLASTIC] >= 20
    assert counts[Bin.PAPER] >= 10
    assert counts[Bin.METAL] >= 8
    assert counts[Bin.GLASS] >= 4
    assert counts[Bin.RESIDUAL] == 6


def test_unknown_strings_are_residual_or_keyword_mapped():
    assert taco_bin("Banana peel") is Bin.RESIDUAL
    assert taco_bin("") is Bin.RESIDUAL
    assert taco_bin("Tin can") is Bin.METAL
    assert taco_bin("Cardboard tray") is Bin.PAPER
    # Whole words only: "scan" is no can, "tube" is no tub.
    assert taco_bin("Scanner receipt") is Bin.RESIDUAL
    assert taco_bin("Tube") is Bin.RESIDUAL


def test_case_insensitive():
    assert taco_bin("DRINK CAN") is Bin.METAL
    assert taco_bin("plastified PAPER bag") is Bin.PLASTIC
    assert taco_bin("thing", "GLASS JAR") is Bin.GLASS
    assert taco_kind("drink CAN") == "drink_can"
    assert taco_kind("FOOD can") == "food_can"


def test_material_splits_paper_and_cardboard():
    assert taco_material("Pizza box", "Carton") is Material.CARDBOARD
    assert taco_material("Egg carton") is Material.CARDBOARD
    assert taco_material("Corrugated carton") is Material.CARDBOARD
    assert taco_material("Normal paper", "Paper") is Material.PAPER
    assert taco_material("Paper cup") is Material.PAPER
    assert taco_material("Drink can") is Material.METAL
    assert taco_material("Cigarette") is Material.OTHER
    for c in TACO_CATEGORIES:
        m = taco_material(c.name, c.supercategory)
        assert MATERIAL_BIN[m] is taco_bin(c.name, c.supercategory), c.name


def test_taco_to_kind_values_are_kinds_and_agree_with_bins():
    assert set(TACO_TO_KIND) <= set(BY_NAME)
    assert set(TACO_TO_KIND.values()) == set(KINDS)
    for name, kind in TACO_TO_KIND.items():
        assert kind in KINDS
        sup = BY_NAME[name].supercategory
        assert MATERIAL_BIN[KIND_MATERIAL[kind]] is taco_bin(name, sup), name
        assert MATERIAL_BIN[KIND_MATERIAL[kind]] is taco_bin(name), name
        assert KIND_MATERIAL[kind] is taco_material(name, sup), name


def test_taco_kind():
    assert taco_kind("Drink can") == "drink_can"
    assert taco_kind("Aerosol") == "aerosol_can"
    assert taco_kind("Clear plastic bottle") == "plastic_bottle"
    assert taco_kind("Other plastic bottle") == "plastic_bottle"
    assert taco_kind("Pizza box") == "cardboard_box"
    assert taco_kind("Tissues") == "crumpled_paper"
    assert taco_kind("Foam cup") == "plastic_cup"
    assert taco_kind("Cigarette") is None
    assert taco_kind("Banana peel") is None
