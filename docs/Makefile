# make -C docs html: the site in docs/_build/html, warnings as errors, the gallery executed
# (make -C docs html SPHINXOPTS="-W -D plot_gallery=0" skips running it)
SPHINXOPTS ?= -W --keep-going
SPHINXBUILD ?= python -m sphinx
BUILDDIR ?= _build

html:
	$(SPHINXBUILD) -b html $(SPHINXOPTS) . $(BUILDDIR)/html

clean:
	rm -rf $(BUILDDIR) auto_examples

.PHONY: html clean
