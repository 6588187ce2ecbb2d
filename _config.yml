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
    # myst-nb: keep stderr outputs visible (the browser check fails a page that shows one)
    nb_output_stderr: show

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
