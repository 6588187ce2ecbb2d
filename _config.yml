# Jupyter Book 1.x configuration (jupyter-book==1.0.4.post1). Built by `make book`:
#   jupyter-book build . -W -n --keep-going --all
# Notebooks are committed with their outputs and rendered as they are; nbval (`make test`) proves
# the outputs are current. Nothing here may need the network at build time (no intersphinx).

title: "CKAN-HAPPO for UAV-assisted mobile crowdsensing"
author: The CKAN-HAPPO book contributors
only_build_toc_files: true

exclude_patterns:
  - _build
  - .venv
  - "**/.ipynb_checkpoints"
  - .pytest_cache
  - .hypothesis
  - .git
  - README.md
  - mcs
  - tests
  - scripts
  - runs

execute:
  execute_notebooks: "off"

# Setting this list replaces MyST's default: every extension a page uses must be here.
parse:
  myst_enable_extensions:
    - amsmath       # \begin{align} ... environments in markdown
    - colon_fence   # :::{exercise} ... ::: blocks
    - deflist       # definition lists
    - dollarmath    # $inline$ and $$display$$ math
    - html_image    # <img> tags with width

bibtex_bibfiles:
  - book/references.bib

sphinx:
  extra_extensions:
    - sphinx_proof
    - sphinx_exercise
    # MathJax 3 shipped inside the built HTML (no CDN): maths renders offline
    - sphinx-mathjax-offline
    # the API reference (book/api.md): pages generated from the docstrings of mcs at build time
    - sphinx.ext.autodoc
    - sphinx.ext.autosummary
    - sphinx.ext.napoleon   # the Args:, Returns:, Raises: and Attributes: sections of the docstrings
  # the API reference's links to the chapters that import each module, and its generated pages
  local_extensions:
    api_chapters: book/_ext
  config:
    bibtex_reference_style: author_year
    bibtex_default_style: plain
    html_show_copyright: false
    # the figure, table and equation numbers that {numref} and {eq} print
    numfig: true
    math_numfig: true
    # "Figure 10.2" for the book's own figures (numbered per chapter), "Fig. 5" for the paper's
    numfig_format:
      figure: "Figure %s"
      table: "Table %s"
      code-block: "Listing %s"
      section: "Section %s"
    # Jupyter Book's default, and the toctrees of book/api.md: autosummary lists its generated pages
    # in them, beside _toc.yml (tests/test_api_reference.py checks that no other page has a toctree)
    suppress_warnings: ["myst.domains", "etoc.toctree"]
    # myst-nb: keep stderr outputs visible (the browser check fails a page that shows one)
    nb_output_stderr: show
    # The API reference: autosummary writes one page per module of book/api.md into book/api/ (not
    # committed, rewritten by every build) from book/_templates/autosummary/module.rst.
    templates_path: ["book/_templates"]
    autosummary_generate: ["book/api.md"]
    autosummary_generate_overwrite: true
    autodoc_member_order: bysource
    autodoc_preserve_defaults: true
    autodoc_inherit_docstrings: false   # a method without a docstring gets none from torch or Gymnasium
    napoleon_numpy_docstring: false
    napoleon_use_ivar: true   # Attributes: sections as fields of their class, not entries of their own
    napoleon_use_rtype: false   # "Returns: dict of arrays: ..." says what it returns in words
    # The signatures and base classes name types of NumPy, PyTorch, Gymnasium, PettingZoo,
    # Stable-Baselines3 and the standard library, which the book does not document and cannot link
    # to offline (no intersphinx). Only those packages' names are ignored: every reference to mcs
    # must resolve.
    nitpick_ignore_regex:
      - ["py:.*", "(numpy|np|torch|scipy|matplotlib|gymnasium|pettingzoo|stable_baselines3)(\\..+)?"]
      - ["py:.*", "(pathlib|collections\\.abc|abc|argparse)\\..+"]

html:
  use_issues_button: false
  use_repository_button: false
  use_edit_page_button: false
  use_multitoc_numbering: true
  home_page_in_navbar: true
  extra_footer: "Built with Jupyter Book from the committed notebooks of the repository."

launch_buttons:
  notebook_interface: classic
  binderhub_url: ""
  jupyterhub_url: ""
  colab_url: ""
  thebe: false
